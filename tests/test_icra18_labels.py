"""The ICRA18 label mapping: the dataset's order and textile names → the schema's properties and classes."""

from __future__ import annotations

import pytest

from clothcli.errors import LabelError
from clothcli.importers.icra18.labels import (
    DATASET_PROPERTIES,
    DATASET_TEXTILES,
    TEXTILE_TABLE,
    convert_labels,
    textile_class_index,
)
from clothcli.schema import load_schema

SCHEMA = load_schema()
# the list, in the dataset's index order (as public code that reads the dataset names them)
PUBLISHED_TEXTILES = ("broadcloth cotton denim fleece hairy leather other polyester suit wool corduroy crepe "
                      "flannel garbardine knit net parka satin velvet woven").split()


def test_textile_table_lists_the_dataset_order_and_covers_every_schema_class_once():
    assert DATASET_TEXTILES == tuple(PUBLISHED_TEXTILES)
    targets = [key for _, key in TEXTILE_TABLE]
    assert sorted(targets) == sorted(SCHEMA.get("textile_type").class_keys())
    assert len(set(targets)) == len(targets) == 20


def test_textile_index_maps_by_name_not_by_position():
    keys = SCHEMA.get("textile_type").class_keys()
    # dataset 0 is broadcloth, but schema 0 (Table I order) is cotton: the orders differ
    assert keys[textile_class_index(0, SCHEMA)] == "broadcloth"
    assert keys[textile_class_index(1, SCHEMA)] == "cotton"
    assert keys[textile_class_index(17, SCHEMA)] == "satin"
    assert keys[textile_class_index(13, SCHEMA)] == "garbardine"
    for i, name in enumerate(PUBLISHED_TEXTILES):
        assert SCHEMA.class_name("textile_type", textile_class_index(i, SCHEMA)).replace(" ", "") == name


def test_every_schema_property_is_read_from_one_position_in_the_dataset_order():
    assert [d for d, _ in DATASET_PROPERTIES][:3] == ["fuzziness", "thickness", "smoothness"]
    assert sorted(key for _, key in DATASET_PROPERTIES) == sorted(SCHEMA.keys())


def test_convert_labels_reads_positions_in_the_dataset_order():
    # fuzziness thickness smoothness wool stretch endurance soft wind season washing textile
    raw = [2, 4, 0, 1, 0, 1, 1, 0, 3, 5, 2]
    labels = convert_labels(raw, SCHEMA)
    named = {k: SCHEMA.get(k).classes[v].key for k, v in labels.items()}
    assert named == {
        "fuzziness": "a_lot_fuzzy", "thickness": "extra_thick", "smoothness": "very_smooth", "woolen": "woolen",
        "stretchiness": "not_stretchy", "durability": "durable", "softness": "soft",
        "wind_proof": "not_wind_proof", "season": "winter", "washing_method": "dry_clean", "textile_type": "denim",
    }


@pytest.mark.parametrize("raw, message", [
    ([0] * 10, "expected a list of 11"),
    ("not a list", "expected a list of 11"),
    ([4, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], "fuzziness: 4 is outside"),
    ([0, 0, 0, 2, 0, 0, 0, 0, 0, 0, 0], "wool-surfaced: 2 is outside"),
    ([0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 20], "textile type 20 is outside"),
    ([0, 0, 0, 0, 0, 0, 0, 0, 0, -1, 0], "washing method: -1 is outside"),
    ([0.5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], "not an integer"),
    ([True, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0], "not an integer"),
])
def test_labels_outside_the_schema_are_refused_not_clipped(raw, message):
    with pytest.raises(LabelError, match=message):
        convert_labels(raw, SCHEMA)

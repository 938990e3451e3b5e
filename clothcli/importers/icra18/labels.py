"""The dataset's label encoding → the schema's classes: ONE explicit table per decision, tested.

`cloth_metadata.json` gives each cloth 11 integers in the dataset's own order (its README): fuzziness,
thickness, smoothness, wool-surfaced, stretchiness, endurance, softness, wind resistance, season, washing
method, textile type. `DATASET_PROPERTIES` names the schema property each position means.

The textile integer indexes the dataset's own class list (`DATASET_TEXTILES`, the order used by public code
that reads the data), which is NOT the paper's Table I order that the schema follows; `TEXTILE_TABLE` maps
each dataset NAME to a schema class key, so the order of neither list matters.

ASSUMPTION (no published table says otherwise): for every other property the dataset's integer IS the
schema's class index, because the schema lists the classes in Table I's order and the dataset was labelled
for that table (0 = not fuzzy / very thin / very smooth / absent ... as in Table I). A value outside the
schema's classes is refused, never clipped.
"""

from __future__ import annotations

from collections.abc import Sequence

from clothcli.errors import LabelError
from clothcli.schema import Schema

# position in a cloth's label list → schema property key
DATASET_PROPERTIES: tuple[tuple[str, str], ...] = (
    ("fuzziness", "fuzziness"),
    ("thickness", "thickness"),
    ("smoothness", "smoothness"),
    ("wool-surfaced", "woolen"),
    ("stretchiness", "stretchiness"),
    ("endurance", "durability"),
    ("softness", "softness"),
    ("wind resistance", "wind_proof"),
    ("season", "season"),
    ("washing method", "washing_method"),
    ("textile type", "textile_type"),
)

# dataset textile index → (dataset name, schema textile_type class key)
TEXTILE_TABLE: tuple[tuple[str, str], ...] = (
    ("broadcloth", "broadcloth"),
    ("cotton", "cotton"),
    ("denim", "denim"),
    ("fleece", "fleece"),
    ("hairy", "hairy"),
    ("leather", "leather"),
    ("other", "other"),
    ("polyester", "polyester"),
    ("suit", "suit"),
    ("wool", "wool"),
    ("corduroy", "corduroy"),
    ("crepe", "crepe"),
    ("flannel", "flannel"),
    ("garbardine", "garbardine"),
    ("knit", "knit"),
    ("net", "net"),
    ("parka", "parka"),
    ("satin", "satin"),
    ("velvet", "velvet"),
    ("woven", "woven"),
)
DATASET_TEXTILES: tuple[str, ...] = tuple(name for name, _ in TEXTILE_TABLE)
TEXTILE_PROPERTY = "textile_type"


def textile_class_index(dataset_index: int, schema: Schema) -> int:
    """The schema's textile class index for the dataset's textile integer, by name."""
    if not 0 <= dataset_index < len(TEXTILE_TABLE):
        raise LabelError(f"textile type {dataset_index} is outside the dataset's 0..{len(TEXTILE_TABLE) - 1}")
    key = TEXTILE_TABLE[dataset_index][1]
    return schema.get(TEXTILE_PROPERTY).class_keys().index(key)


def convert_labels(raw: Sequence[object], schema: Schema) -> dict[str, int]:
    """One cloth's 11 dataset integers → {schema property key: schema class index}; LabelError if any is off."""
    if not isinstance(raw, (list, tuple)) or len(raw) != len(DATASET_PROPERTIES):
        raise LabelError(f"expected a list of {len(DATASET_PROPERTIES)} integer labels, got {raw!r}")
    labels: dict[str, int] = {}
    for (dataset_name, key), value in zip(DATASET_PROPERTIES, raw, strict=True):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or int(value) != value:
            raise LabelError(f"{dataset_name}: {value!r} is not an integer label")
        index = int(value)
        if key == TEXTILE_PROPERTY:
            labels[key] = textile_class_index(index, schema)
            continue
        prop = schema.get(key)
        if not 0 <= index < prop.n_classes:
            raise LabelError(f"{dataset_name}: {index} is outside {key}'s classes 0..{prop.n_classes - 1}")
        labels[key] = index
    return labels

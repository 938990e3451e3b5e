"""The property schema: the paper's Table I / II, parsing of assignments, and every malformed-schema path."""

from __future__ import annotations

import pytest

from clothcli.cli.app import run
from clothcli.errors import LabelError, SchemaError
from clothcli.schema import load_schema, parse_schema

PAPER_CLASS_COUNTS = {  # Table I headings / Table II chance = 1 / classes
    "thickness": 5, "smoothness": 5, "fuzziness": 4, "softness": 2, "stretchiness": 2, "durability": 2,
    "woolen": 2, "wind_proof": 2, "season": 4, "textile_type": 20, "washing_method": 6,
}
PAPER_CHANCE = {"thickness": 0.2, "smoothness": 0.2, "fuzziness": 0.25, "softness": 0.5, "season": 0.25,
                "textile_type": 0.05, "washing_method": 0.17}


def _doc(**over):
    doc = {"version": 1, "properties": [
        {"key": "thickness", "name": "Thickness", "kind": "ordinal",
         "classes": [{"key": "thin", "name": "thin"}, {"key": "thick", "name": "thick"}]},
        {"key": "woolen", "name": "Woolen", "kind": "binary",
         "classes": [{"key": "no", "name": "no"}, {"key": "yes", "name": "yes"}]},
    ]}
    doc.update(over)
    return doc


def test_packaged_schema_matches_the_paper():
    schema = load_schema()
    assert schema.version == 1
    assert {p.key: p.n_classes for p in schema.properties} == PAPER_CLASS_COUNTS
    for key, chance in PAPER_CHANCE.items():
        assert schema.get(key).chance == pytest.approx(chance, abs=0.005)
    assert {p.key for p in schema.properties if p.kind == "binary"} == {
        "softness", "stretchiness", "durability", "woolen", "wind_proof"}
    assert schema.get("thickness").classes[4].example == "down coat"
    assert schema.get("fuzziness").classes[3].key == "very_fuzzy"  # the fourth class the paper does not name
    assert schema.tag() == {"schema_version": 1, "schema_hash": schema.content_hash}


def test_assignments_accept_keys_prefixes_names_and_indices():
    schema = load_schema()
    got = schema.parse_assignments(["thickness=2", "textile=denim", "season=spring/fall", "wind-proof=1",
                                    "wash=Dry Clean", "fuzz=a little fuzzy"])
    assert got == {"thickness": 2, "textile_type": 3, "season": 2, "wind_proof": 1, "washing_method": 5,
                   "fuzziness": 1}


@pytest.mark.parametrize("item, names", [
    ("thickness=9", ["thickness", "0=very_thin", "4=extra_thick"]),
    ("thickness=-1", ["thickness", "very_thin"]),
    ("textile=silk", ["textile_type", "denim"]),
    ("colour=red", ["colour", "thickness", "washing_method"]),
    ("s=1", ["ambiguous", "smoothness", "softness"]),
    ("thickness", ["PROPERTY=VALUE"]),
])
def test_bad_assignment_names_what_is_allowed(item, names):
    with pytest.raises(LabelError) as err:
        load_schema().parse_assignments([item])
    for name in names:
        assert name in str(err.value)


def test_hash_follows_keys_not_display_text():
    base = parse_schema(_doc())
    renamed = _doc()
    renamed["properties"][0]["classes"][0]["name"] = "rather thin"
    assert parse_schema(renamed).content_hash == base.content_hash
    rekeyed = _doc()
    rekeyed["properties"][0]["classes"][0]["key"] = "slim"
    assert parse_schema(rekeyed).content_hash != base.content_hash


@pytest.mark.parametrize("doc, message", [
    (["a list"], "mapping at the top level"),
    (_doc(version=2), "unknown schema version 2"),
    (_doc(version=True), "unknown schema version True"),
    (_doc(version=None), "unknown schema version None"),
    (_doc(properties=[]), "non-empty list"),
    (_doc(properties=[{"key": "a", "kind": "fuzzy", "classes": []}]), "'kind' must be one of"),
    (_doc(properties=[{"key": "a", "kind": "binary", "classes": [{"key": "x", "name": "x"}] * 3}]),
     "exactly two classes"),
    (_doc(properties=[{"key": "a", "kind": "ordinal", "classes": [{"key": "x", "name": "x"}] * 2}]),
     "duplicate class key"),
    (_doc(properties=[{"key": "a", "kind": "ordinal", "classes": [{"key": "x"}, {"key": "y"}]}]),
     "needs string 'key' and 'name'"),
    (_doc(properties=[_doc()["properties"][0]] * 2), "duplicate key 'thickness'"),
])
def test_malformed_schema_is_refused_naming_the_field(doc, message):
    with pytest.raises(SchemaError, match=message):
        parse_schema(doc, "s.yaml")


def test_invalid_yaml_names_the_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("version: 1\nproperties:\n  - key: [unclosed\n")
    with pytest.raises(SchemaError, match=r"not valid YAML at line \d"):
        load_schema(bad)


def test_env_var_picks_the_schema_every_command_uses(tmp_path, monkeypatch):
    import yaml

    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(_doc()))
    monkeypatch.setenv("CLOTHCLI_SCHEMA", str(other))
    assert load_schema().keys() == ["thickness", "woolen"]


@pytest.mark.parametrize("text, message", [
    ("version: 1\nproperties: [\n", "not valid YAML"),
    ("version: 7\nproperties: []\n", "unknown schema version 7"),
])
def test_cli_with_a_bad_schema_is_one_line(tmp_path, monkeypatch, capsys, text, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    monkeypatch.setenv("CLOTHCLI_SCHEMA", str(bad))
    assert run(["--data", str(tmp_path / "d"), "label", "42", "thickness=1"]) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err
    assert not (tmp_path / "d").exists()


def test_cli_schema_table_shows_version_hash_classes_and_chance(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    assert run(["--data", str(tmp_path), "label", "--schema"]) == 0
    out = capsys.readouterr().out
    schema = load_schema()
    assert schema.content_hash in out and "schema v1" in out
    for text in ("textile_type", "categorical", "0.05", "crepe dress", "very_fuzzy"):
        assert text in out

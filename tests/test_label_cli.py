"""`clothcli label`: assignments, refusals, interactive prompting, show / history, CSV import and export."""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from clothcli.cli.app import run
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog

EXAMPLE_CSV = Path(__file__).resolve().parent.parent / "examples" / "labels.csv"


def _run(root, *argv):
    return run(["--data", str(root), *argv])


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    return err


def _labels(root, garment_id):
    with Catalog.open(root) as cat:
        return cat.labels(garment_id, load_schema())


def test_out_of_range_value_is_one_line_naming_the_property_and_its_classes(tmp_path, capsys):
    assert _run(tmp_path, "label", "42", "thickness=9") != 0
    err = _one_line_error(capsys)
    assert "thickness" in err and "9" in err
    for cls in ("very_thin", "thin", "thick", "very_thick", "extra_thick"):
        assert cls in err
    assert not (tmp_path / "catalog.sqlite").exists()  # refused before anything was opened


def test_label_then_show(tmp_path, capsys):
    assert _run(tmp_path, "label", "42", "thickness=2", "textile=denim", "--new") == 0
    capsys.readouterr()
    assert _run(tmp_path, "label", "--show", "42") == 0
    out = capsys.readouterr().out
    assert "thick" in out and "denim" in out and "person" in out
    assert _labels(tmp_path, 42) == {"thickness": 2, "textile_type": 3}


@pytest.mark.parametrize("argv, words", [
    (["label", "abc", "thickness=1"], ["garment id", "abc", "not an integer"]),
    (["label", "4.2", "thickness=1"], ["not an integer"]),
    (["label", "--", "-3", "thickness=1"], ["negative"]),
    (["label", "-3", "thickness=1"], ["garment id -3 is negative"]),
    (["label", "--show", "x1"], ["not an integer"]),
    (["label", "42", "colour=red"], ["colour", "thickness", "washing_method"]),
    (["label", "42", "thickness"], ["PROPERTY=VALUE"]),
    (["label", "42", "s=1"], ["ambiguous"]),
    (["label", "42", "textile=silk"], ["textile_type", "denim", "other"]),
    (["label"], ["give a garment id"]),
    (["label", "--show", "--schema"], ["choose one of"]),
    (["label", "--show", "42", "thickness=1"], ["takes no PROPERTY=VALUE"]),
    (["label", "42", "thickness=1", "--kind", "guess"], ["label kind", "person"]),
    (["label", "42", "thickness=[/x]"], ["'[/x]' is not a class"]),  # rich markup in input is shown, not parsed
    (["label", "42", "--bogus"], ["No such option: --bogus", "clothcli label --help"]),
])
def test_bad_input_is_one_line_and_stores_nothing(tmp_path, capsys, argv, words):
    assert _run(tmp_path, *argv) != 0
    err = _one_line_error(capsys)
    for w in words:
        assert w in err
    assert not (tmp_path / "catalog.sqlite").exists()


def test_relabelling_keeps_history(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "160")
    assert _run(tmp_path, "label", "42", "thickness=2", "--author", "ann", "--new") == 0
    assert _run(tmp_path, "label", "42", "thick=very thin", "--author", "bob") == 0
    assert _labels(tmp_path, 42) == {"thickness": 0}
    capsys.readouterr()
    assert _run(tmp_path, "label", "--history", "42") == 0
    out = capsys.readouterr().out
    assert "ann" in out and "bob" in out and "very_thin" in out and "thick " in out


def test_show_all_garments_names_each_labels_kind(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    assert _run(tmp_path, "label", "1", "season=winter", "--new") == 0
    assert _run(tmp_path, "label", "2", "woolen=1", "--kind", "imported", "--new") == 0
    capsys.readouterr()
    assert _run(tmp_path, "label", "--show") == 0
    out = capsys.readouterr().out
    assert "season=winter/p" in out and "woolen=woolen/i" in out and "1/11" in out


def test_interactive_asks_every_property_and_enter_keeps(tmp_path, capsys, monkeypatch):
    assert _run(tmp_path, "label", "42", "thickness=1", "season=summer", "--new") == 0
    # thickness: Enter keeps thin; smoothness: a bad answer then 'satin'-class by index; fuzziness by name;
    # the rest Enter, except textile (key) and season (index)
    answers = ["", "9", "0", "a lot fuzzy", "", "", "", "", "", "3", "denim", ""]
    monkeypatch.setattr("sys.stdin", io.StringIO("\n".join(answers) + "\n"))
    assert _run(tmp_path, "label", "42") == 0
    out = capsys.readouterr().out
    assert "smoothness: '9' is not a class" in out
    assert _labels(tmp_path, 42) == {"thickness": 1, "smoothness": 0, "fuzziness": 2, "season": 3,
                                     "textile_type": 3}
    with Catalog.open(tmp_path) as cat:  # thickness was kept, not relabelled
        assert sum(r["property"] == "thickness" for r in cat.label_history(42)) == 1


def test_interactive_without_input_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr("sys.stdin", io.StringIO(""))
    assert _run(tmp_path, "label", "42", "--new") != 0
    assert "PROPERTY=VALUE" in capsys.readouterr().err
    assert _labels(tmp_path, 42) == {}


def test_export_import_round_trip(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert _run(a, "label", "3", "thickness=thin", "wash=hand_wash", "--new") == 0
    assert _run(a, "label", "5", "season=2", "--new") == 0
    csv = tmp_path / "labels.csv"
    assert _run(a, "label", "--export", str(csv)) == 0
    lines = csv.read_text().splitlines()
    assert lines[0].split(",") == ["garment_id", *load_schema().keys()]
    assert lines[1] == "3,thin,,,,,,,,,,hand_wash"
    assert _run(b, "label", "--import", str(csv), "--new") == 0
    assert _labels(b, 3) == _labels(a, 3) and _labels(b, 5) == {"season": 2}
    with Catalog.open(b) as cat:
        assert cat.label_kinds(3) == {"imported"}


@pytest.mark.parametrize("body, words", [
    ("garment_id,thickness,textile\n1,thin,denim\n2,thin,silk\n", ["line 3", "column textile_type", "silk"]),
    ("garment_id,thickness\n1,thin\nx7,thin\n", ["line 3", "column garment_id", "x7"]),
    ("garment_id,colour\n1,red\n", ["line 1", "colour", "unknown property"]),
    ("id,thickness\n1,thin\n1,thick\n", ["line 3", "garment 1 already on line 2"]),
    ("garment_id,thickness\n1,thin,extra\n", ["line 2", "3 cells"]),
    ("thickness,garment_id\n", ["column 1", "garment_id"]),
    ("garment_id,thickness,thick\n", ["two columns"]),
    ("", ["empty"]),
])
def test_bad_csv_names_file_line_and_column_and_writes_nothing(tmp_path, capsys, body, words):
    csv = tmp_path / "bad.csv"
    csv.write_text(body)
    assert _run(tmp_path / "d", "label", "--import", str(csv)) != 0
    err = _one_line_error(capsys)
    assert "bad.csv" in err
    for w in words:
        assert w in err
    assert not (tmp_path / "d").exists()


def test_show_of_an_unknown_garment_is_one_line(tmp_path, capsys):
    assert _run(tmp_path, "label", "1", "season=winter", "--new") == 0
    for flag in ("--show", "--history"):
        assert _run(tmp_path, "label", flag, "99") == 1
        assert "no garment 99" in _one_line_error(capsys)


def test_import_missing_file_is_one_line(tmp_path, capsys):
    assert _run(tmp_path, "label", "--import", str(tmp_path / "none.csv")) != 0
    assert "none.csv" in _one_line_error(capsys)


def test_example_labels_csv_imports(tmp_path):
    assert _run(tmp_path, "label", "--import", str(EXAMPLE_CSV), "--kind", "person", "--new") == 0
    with Catalog.open(tmp_path) as cat:
        garments = [g["garment_id"] for g in cat.garments()]
        assert len(garments) >= 3
        assert all(len(cat.labels(g, load_schema())) == 11 for g in garments)


def _garments(root) -> list[int]:
    with Catalog.open(root) as cat:
        return [int(g["garment_id"]) for g in cat.garments()]


def test_an_unknown_garment_is_created_only_with_new(tmp_path, capsys):
    """Issue 18, item 8: `label 777 thickness=1` silently created garment 777."""
    for g in (1, 2, 3):
        assert _run(tmp_path, "label", str(g), "season=winter", "--new") == 0
    capsys.readouterr()
    assert _run(tmp_path, "label", "777", "thickness=1") == 2
    err = _one_line_error(capsys)
    assert "garment 777 is not in the catalog" in err and "ids 1..3" in err and "--new" in err
    csv = tmp_path / "more.csv"
    csv.write_text("garment_id,thickness\n2,thin\n778,thin\n779,thick\n")
    assert _run(tmp_path, "label", "--import", str(csv)) == 2
    assert "2 garments (778, 779) are not in the catalog" in _one_line_error(capsys)
    assert _garments(tmp_path) == [1, 2, 3] and _labels(tmp_path, 2) == {"season": 3}
    assert _run(tmp_path, "label", "777", "thickness=1", "--new") == 0
    assert _run(tmp_path, "label", "--import", str(csv), "--new") == 0
    assert _garments(tmp_path) == [1, 2, 3, 777, 778, 779]


def test_an_unknown_garment_on_a_terminal_is_a_question(tmp_path):
    import os
    import sys

    import pexpect

    assert _run(tmp_path, "label", "1", "season=winter", "--new") == 0
    clothcli = str(Path(sys.executable).with_name("clothcli"))
    env = dict(os.environ, TERM="xterm-256color")
    for answer, code, garments in (("n", 2, [1]), ("y", 0, [1, 7])):
        child = pexpect.spawn(clothcli, ["--data", str(tmp_path), "label", "7", "thickness=thin"], env=env,
                              encoding="utf-8", timeout=60, dimensions=(40, 160))
        child.expect(r"garment 7 is not in the catalog .*create\? \[y/N\]")
        child.sendline(answer)
        child.expect(pexpect.EOF)
        child.close()
        assert child.exitstatus == code and _garments(tmp_path) == garments


def test_a_person_cannot_write_sim_truth(tmp_path, capsys):
    """`--kind sim_truth` from a person was accepted, printed, and then lost to the person's own label."""
    assert _run(tmp_path, "label", "42", "thickness=1", "--new") == 0
    csv = tmp_path / "truth.csv"
    csv.write_text("garment_id,thickness\n42,thick\n")
    for argv in (["label", "42", "thickness=2", "--kind", "sim_truth"],
                 ["label", "--import", str(csv), "--kind", "sim_truth"]):
        assert _run(tmp_path, *argv) == 2
        err = _one_line_error(capsys)
        assert "sim_truth" in err and "simulator" in err and "person or imported" in err
    with Catalog.open(tmp_path) as cat:
        assert cat.label_kinds(42) == {"person"} and len(cat.label_history(42)) == 1

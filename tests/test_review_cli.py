"""Non-interactive review: --set, --accept-auto, --export, and every way a user can get them wrong."""

from __future__ import annotations

from pathlib import Path

import matplotlib.image as mpimg
import pytest
from review_fixtures import SESSION_ID, build_dataset

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog


def _review(root: Path, *args: str) -> int:
    return run(["--data", str(root), "review", *args])


def _states(root: Path, ids: list[int]) -> list[str]:
    with Catalog.open(root, create=False) as catalog:
        return [catalog.iteration(i).review_state for i in ids]


def _n_reviews(root: Path) -> int:
    with Catalog.open(root, create=False) as catalog:
        return catalog.conn.execute("SELECT COUNT(*) FROM reviews").fetchone()[0]


def _one_error_line(capsys: pytest.CaptureFixture[str], *words: str) -> None:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error:"), err
    for word in words:
        assert word in err


def test_set_accepts_ids_session_index_and_paths(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path, n=3)
    path = tmp_path / "recordings" / "g0042" / SESSION_ID / "iter_0002.h5"
    assert _review(tmp_path, "--set", "invalid", str(ids[0]), f"{SESSION_ID}/1", str(path),
                   "--note", "smudged gel", "--author", "ana") == 0
    assert _states(tmp_path, ids) == ["invalid"] * 3
    with Catalog.open(tmp_path, create=False) as catalog:
        (review,) = catalog.review_history(ids[0])
    assert (review["source"], review["author"], review["note"]) == ("person", "ana", "smudged gel")


def test_re_review_keeps_history_and_the_latest_verdict_counts(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path, n=1, contacts=[True])
    assert _review(tmp_path, "--set", "invalid", str(ids[0])) == 0
    assert _review(tmp_path, "--set", "valid", str(ids[0])) == 0
    with Catalog.open(tmp_path, create=False) as catalog:
        assert [r["verdict"] for r in catalog.review_history(ids[0])] == ["invalid", "valid"]
        assert catalog.iteration(ids[0]).effective_valid is True


def test_set_with_one_unknown_iter_writes_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path, n=2)
    assert _review(tmp_path, "--set", "valid", str(ids[0]), f"{SESSION_ID}/99", str(ids[1])) != 0
    _one_error_line(capsys, f"{SESSION_ID}/99")
    assert _n_reviews(tmp_path) == 0


@pytest.mark.parametrize("args, words", [
    (["--set", "maybe", "1"], ["maybe"]),
    (["--set", "valid"], ["at least one iteration"]),
    (["--set", "valid", "not-a-ref"], ["not-a-ref"]),
    (["--set", "valid", "/elsewhere/iter_0000.h5"], ["not under the dataset root"]),
    (["--set", "valid", "--accept-auto", "1"], ["exclude each other"]),
    (["--accept-auto", "--export", "x"], ["exclude each other"]),
    (["--unreviewed", "--all"], ["exclude each other"]),
    (["--accept-auto", "--all"], ["--accept-auto"]),
    (["1", "2"], ["--set"]),
    (["--garment", "7"], ["no garment 7"]),
    (["--garment", "forty"], ["not an integer"]),
    (["--session", "g0042-c-nope"], ["no session"]),
])
def test_bad_input_is_one_line_and_nothing_is_written(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                                       args: list[str], words: list[str]) -> None:
    build_dataset(tmp_path, n=2)
    assert _review(tmp_path, *args) != 0
    _one_error_line(capsys, *words)
    assert _n_reviews(tmp_path) == 0


def test_no_catalog_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _review(tmp_path / "empty", "--accept-auto") != 0
    _one_error_line(capsys, "no catalog")
    assert not (tmp_path / "empty").exists()


def test_accept_auto_fills_only_unreviewed_with_source_auto(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path, n=4, contacts=[True, False, True, False])
    assert _review(tmp_path, "--set", "invalid", str(ids[0])) == 0  # a person disagreed with "contact"
    assert _review(tmp_path, "--accept-auto") == 0
    assert _states(tmp_path, ids) == ["invalid", "invalid", "valid", "invalid"]
    with Catalog.open(tmp_path, create=False) as catalog:
        assert [r["source"] for r in catalog.review_history(ids[0])] == ["person"]
        assert [r["source"] for r in catalog.review_history(ids[2])] == ["auto"]
        counts = catalog.review_counts(garment_id=42)
    assert counts == {"valid": 1, "invalid": 3, "unreviewed": 0, "effective_valid": 1, "effective_invalid": 3,
                      "total": 4}
    assert _review(tmp_path, "--accept-auto") == 0  # nothing left: no second verdict
    assert _n_reviews(tmp_path) == 4


def test_accept_auto_respects_the_session_selection(tmp_path: Path) -> None:
    ids_a = build_dataset(tmp_path, n=2)
    ids_b = build_dataset(tmp_path, n=2, session_id="g0042-c-other")
    assert _review(tmp_path, "--accept-auto", "--session", "g0042-c-other") == 0
    assert _states(tmp_path, ids_a) == ["unreviewed", "unreviewed"]
    assert _states(tmp_path, ids_b) == ["valid", "invalid"]


def test_counts_by_review_state_match_the_verdicts(tmp_path: Path) -> None:
    """What `data info` shows: valid / invalid / unreviewed from the catalog, effective flag as documented."""
    ids = build_dataset(tmp_path, n=5, contacts=[True, True, False, False, True])
    assert _review(tmp_path, "--set", "valid", str(ids[2])) == 0
    assert _review(tmp_path, "--set", "invalid", str(ids[0]), str(ids[1])) == 0
    with Catalog.open(tmp_path, create=False) as catalog:
        counts = catalog.review_counts()
        rows = catalog.iterations()
    assert (counts["valid"], counts["invalid"], counts["unreviewed"]) == (1, 2, 2)
    # unreviewed ones fall back on the automatic verdict: ids[3] no contact, ids[4] contact
    assert [r.effective_valid for r in rows] == [False, False, True, False, True]
    assert counts["effective_valid"] == 2


def test_export_writes_one_readable_sheet_per_iteration(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path / "data", n=3)
    out = tmp_path / "sheets"
    assert _review(tmp_path / "data", "--export", str(out)) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [f"{SESSION_ID}_{i:04d}.png" for i in range(3)]
    image = mpimg.imread(out / names[0])
    assert image.shape[0] > 800 and image.shape[1] > 1200
    assert image[..., :3].std() > 0.05  # a drawing, not a blank page
    assert _states(tmp_path / "data", ids) == ["unreviewed"] * 3  # exporting decides nothing


def test_export_unreviewed_only_and_a_damaged_file_does_not_stop_the_rest(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path / "data", n=3)
    assert _review(tmp_path / "data", "--set", "valid", str(ids[0])) == 0
    damaged = tmp_path / "data" / "recordings" / "g0042" / SESSION_ID / "iter_0002.h5"
    damaged.write_bytes(damaged.read_bytes()[:300])
    out = tmp_path / "sheets"
    assert _review(tmp_path / "data", "--export", str(out), "--unreviewed") != 0
    assert sorted(p.name for p in out.iterdir()) == [f"{SESSION_ID}_0001.png"]
    captured = capsys.readouterr()
    assert f"{SESSION_ID}/2" in captured.out and "1 of 2" in captured.err


def test_export_into_a_file_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    build_dataset(tmp_path / "data", n=1)
    target = tmp_path / "taken.png"
    target.write_bytes(b"x")
    assert _review(tmp_path / "data", "--export", str(target)) != 0
    _one_error_line(capsys, "not a folder")
    assert target.read_bytes() == b"x"


def test_data_info_counts_match_the_verdicts(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """`clothcli data info` after a person's verdicts and accepted automatic ones."""
    ids = build_dataset(tmp_path, n=6, contacts=[True, True, False, False, True, False])
    assert _review(tmp_path, "--set", "invalid", str(ids[0]), str(ids[1])) == 0
    assert _review(tmp_path, "--set", "valid", str(ids[2])) == 0
    capsys.readouterr()
    assert run(["--data", str(tmp_path), "data", "info"]) == 0
    row = next(line.split() for line in capsys.readouterr().out.splitlines() if line.split()[:1] == ["42"])
    # garment source sessions (by kind) iterations valid invalid unreviewed usable ...
    assert row[2:9] == ["1", "(c1)", "6", "1", "2", "3", "2"]  # usable: ids[2] by verdict, ids[4] by contact
    assert _review(tmp_path, "--accept-auto") == 0
    capsys.readouterr()
    assert run(["--data", str(tmp_path), "data", "info"]) == 0
    row = next(line.split() for line in capsys.readouterr().out.splitlines() if line.split()[:1] == ["42"])
    assert row[2:9] == ["1", "(c1)", "6", "2", "4", "0", "2"]


def test_export_on_several_processes_draws_the_same_sheets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    build_dataset(tmp_path / "data", n=3)
    damaged = tmp_path / "data" / "recordings" / "g0042" / SESSION_ID / "iter_0001.h5"
    damaged.write_bytes(b"not hdf5")
    assert _review(tmp_path / "data", "--export", str(tmp_path / "one"), "--jobs", "1") != 0
    capsys.readouterr()
    assert _review(tmp_path / "data", "--export", str(tmp_path / "two"), "--jobs", "2") != 0
    captured = capsys.readouterr()
    one, two = sorted((tmp_path / "one").iterdir()), sorted((tmp_path / "two").iterdir())
    assert [p.name for p in two] == [f"{SESSION_ID}_{i:04d}.png" for i in (0, 2)]
    assert [p.read_bytes() for p in one] == [p.read_bytes() for p in two]  # one renderer, whatever the process
    assert f"{SESSION_ID}/1" in captured.out and "1 of 3" in captured.err
    assert not [p for p in (tmp_path / "two").iterdir() if p.name.startswith(".")]  # no temporary file left

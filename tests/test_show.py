"""`clothcli show ITER`: the contact sheet PNG and the attributes table, by any kind of reference."""

from __future__ import annotations

import shutil
from pathlib import Path

import matplotlib.image as mpimg
import pytest
from review_fixtures import SESSION_ID, build_dataset

from clothcli.cli.app import run


def _show(root: Path, *args: str) -> int:
    return run(["--data", str(root), "show", *args])


def test_show_by_id_writes_the_sheet_and_prints_the_attributes(tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path / "data", n=2)
    assert run(["--data", str(tmp_path / "data"), "review", "--set", "invalid", str(ids[1]), "--note", "ghost"]) == 0
    capsys.readouterr()
    out = tmp_path / "sheet.png"
    assert _show(tmp_path / "data", str(ids[1]), "--out", str(out), "--no-images") == 0
    text = capsys.readouterr().out
    for expected in (f"{SESSION_ID}/1", "no contact", "invalid (person)", "INVALID", "gripper yaw (deg)", "17.2",
                     "ghost", f"contact sheet: {out}"):
        assert expected in text, expected
    image = mpimg.imread(out)
    assert image.shape[0] > 800 and image[..., :3].std() > 0.05


def test_show_by_session_index_and_by_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    build_dataset(tmp_path / "data", n=2)
    path = tmp_path / "data" / "recordings" / "g0042" / SESSION_ID / "iter_0000.h5"
    assert _show(tmp_path / "data", f"{SESSION_ID}/0", "--out", str(tmp_path / "a.png")) == 0
    assert _show(tmp_path / "data", str(path), "--out", str(tmp_path / "b.png")) == 0
    assert (tmp_path / "a.png").stat().st_size > 10_000 and (tmp_path / "b.png").exists()
    assert "unreviewed" in capsys.readouterr().out


def test_show_a_file_outside_any_catalog(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    build_dataset(tmp_path / "data", n=1)
    loose = tmp_path / "loose.h5"
    shutil.copy(tmp_path / "data" / "recordings" / "g0042" / SESSION_ID / "iter_0000.h5", loose)
    assert _show(tmp_path / "nowhere", str(loose), "--out", str(tmp_path / "c.png")) == 0
    assert "not in catalog" in capsys.readouterr().out
    assert (tmp_path / "c.png").exists()


@pytest.mark.parametrize("ref, words", [("99", ["no iteration '99'"]), (f"{SESSION_ID}/7", ["no iteration"]),
                                        ("banana", ["not an iteration reference"])])
def test_show_unknown_iteration_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], ref: str,
                                            words: list[str]) -> None:
    build_dataset(tmp_path, n=1)
    assert _show(tmp_path, ref) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_show_damaged_recording_and_bad_out_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path, n=2)
    assert _show(tmp_path, str(ids[0]), "--out", str(tmp_path / "sheet.jpg")) != 0
    assert "PNG" in capsys.readouterr().err
    damaged = tmp_path / "recordings" / "g0042" / SESSION_ID / "iter_0001.h5"
    damaged.write_bytes(b"not hdf5 at all")
    assert _show(tmp_path, str(ids[1]), "--out", str(tmp_path / "d.png")) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "not a readable HDF5 file" in err
    assert not (tmp_path / "d.png").exists()

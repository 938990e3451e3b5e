"""The iteration file: round trip, layout any HDF5 reader decodes, atomic write, and every damaged-file path."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import h5py
import numpy as np
import pytest
from factories import make_record

from clothcli.errors import RecordingError
from clothcli.store.recording import (
    FORMAT_VERSION,
    FRAME_CODECS,
    frame_count,
    open_iteration,
    read_iteration,
    stored_contact,
    verify_frames,
    write_iteration,
)


def _write(tmp_path, **kw):
    rec = make_record(**kw)
    return rec, write_iteration(tmp_path / "iter_0000.h5", rec)


def test_round_trip_keeps_every_field(tmp_path):
    rec = make_record(n_frames=7)
    rec.candidates_m = np.arange(12, dtype=np.float32).reshape(4, 3)
    rec.depth_image_m = np.full((6, 8), 0.9, np.float32)
    rec.descent_z_m = 0.012
    rec.attrs = {"policy": "random", "importer": "none"}
    back = read_iteration(write_iteration(tmp_path / "a.h5", rec))
    for f in dataclasses.fields(rec):
        want, got = getattr(rec, f.name), getattr(back, f.name)
        if isinstance(want, np.ndarray):
            np.testing.assert_array_equal(got, want, err_msg=f.name)
        else:
            assert got == want, f.name
    assert back.frames_rgb.dtype == np.uint8 and back.n_frames == 7


@pytest.mark.parametrize("codec", FRAME_CODECS)
def test_layout_is_plain_hdf5_one_chunk_per_frame_background_one_chunk(tmp_path, codec):
    rec = make_record(n_frames=5, height=30, width=40)
    path = write_iteration(tmp_path / "iter_0000.h5", rec, frame_codec=codec)
    with h5py.File(path, "r") as h5:
        frames, background = h5["gelsight/frames"], h5["gelsight/background"]
        assert frames.chunks == (1, 30, 40, 3) and background.chunks == (30, 40, 3)
        want = "gzip" if codec == "deflate" else None
        assert frames.compression == want and background.compression == want
        assert frames.fletcher32 == (codec == "fletcher32")  # a damaged chunk is detected either way
        np.testing.assert_array_equal(frames[()], rec.frames_rgb)  # h5py's own filters decode it: no plugin
        np.testing.assert_array_equal(background[()], rec.background_rgb)
        assert h5.attrs["format_version"] == FORMAT_VERSION == 2
        assert h5["depth/patch_m"].attrs["size_m"] == pytest.approx(0.11)
        assert h5["gripper/force_n"].shape == (5,)
    with open_iteration(path) as h5:
        np.testing.assert_array_equal(h5["gelsight/frames"][3], rec.frames_rgb[3])


def test_zero_frame_iteration_round_trips(tmp_path):
    rec = make_record(n_frames=0)
    rec.outcome, rec.fault_reason = "fault", "gripper timeout"
    back = read_iteration(write_iteration(tmp_path / "f.h5", rec))
    assert back.n_frames == 0 and back.fault_reason == "gripper timeout"


def test_metadata_read_skips_frames_but_frame_count_knows(tmp_path):
    _, path = _write(tmp_path, n_frames=9)
    assert read_iteration(path, frames=False).n_frames == 0
    assert frame_count(path) == 9 and verify_frames(path, every_frame=True) == 9


def test_finished_file_is_never_rewritten_and_no_temp_is_left(tmp_path):
    rec, path = _write(tmp_path)
    before = path.read_bytes()
    with pytest.raises(RecordingError, match="never rewritten"):
        write_iteration(path, rec)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["iter_0000.h5"]


def test_invalid_record_writes_nothing(tmp_path):
    rec = make_record()
    rec.frames_rgb = rec.frames_rgb.astype(np.float32)
    with pytest.raises(RecordingError, match="uint8"):
        write_iteration(tmp_path / "x.h5", rec)
    rec = make_record()
    rec.gripper_force_n = rec.gripper_force_n[:-1]
    with pytest.raises(RecordingError, match="gripper_force_n"):
        write_iteration(tmp_path / "x.h5", rec)
    assert list(tmp_path.iterdir()) == []


def test_unknown_format_version_is_refused_by_name(tmp_path):
    _, path = _write(tmp_path)
    with h5py.File(path, "r+") as h5:  # what a future clothcli would write
        h5.attrs["format_version"] = 99
    for reader in (read_iteration, open_iteration, frame_count):
        with pytest.raises(RecordingError, match="format version 99 is not supported"):
            reader(path)


def test_other_hdf5_file_is_refused(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as h5:
        h5["x"] = np.zeros(3)
    with pytest.raises(RecordingError, match="not a clothcli iteration file"):
        read_iteration(path)


@pytest.mark.parametrize("keep_fraction", [0.0, 0.01, 0.5, 0.95])
def test_truncated_file_is_a_recording_error(tmp_path, keep_fraction):
    _, path = _write(tmp_path, n_frames=10, height=60, width=80)
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * keep_fraction)])
    for reader in (read_iteration, verify_frames, frame_count):
        with pytest.raises(RecordingError, match="iter_0000.h5"):
            reader(path)


def test_damaged_frame_chunk_is_a_recording_error(tmp_path):
    _, path = _write(tmp_path, n_frames=6)
    with h5py.File(path, "r") as h5:
        info = h5["gelsight/frames"].id.get_chunk_info(3)
    data = bytearray(path.read_bytes())
    data[info.byte_offset: info.byte_offset + info.size] = b"\x00garbage" * (info.size // 8) + b"\x00" * (
        info.size % 8)
    path.write_bytes(bytes(data))
    verify_frames(path)  # first and last frame are intact
    with pytest.raises(RecordingError, match="damaged recording"):
        verify_frames(path, every_frame=True)
    with pytest.raises(RecordingError, match="damaged recording"):
        read_iteration(path)


def test_missing_and_non_hdf5_files(tmp_path):
    with pytest.raises(RecordingError, match="no such recording"):
        read_iteration(tmp_path / "nope.h5")
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5 at all")
    with pytest.raises(RecordingError, match="not a readable HDF5 file"):
        read_iteration(junk)


def test_per_frame_contact_measure_round_trips(tmp_path):
    rec = make_record(n_frames=6)
    rec.frame_scores = np.linspace(0, 0.3, 6).astype(np.float32)
    rec.verdict_version, rec.max_contact_index = 3, 5
    path = write_iteration(tmp_path / "a.h5", rec)
    with open_iteration(path) as h5:
        stored = stored_contact(h5)
    assert (stored.verdict_version, stored.max_contact_index, stored.n_frames) == (3, 5, 6)
    np.testing.assert_array_equal(stored.frame_scores, rec.frame_scores)
    back = read_iteration(path)
    assert back.verdict_version == 3 and back.max_contact_index == 5 and back.format_version == 2


def test_a_recording_without_the_measure_says_so(tmp_path):
    _, path = _write(tmp_path)
    with open_iteration(path) as h5:
        assert stored_contact(h5).verdict_version == 0


def test_format_1_files_written_by_the_landed_code_still_read():
    """tests/data/format1_iter.h5 was written by clothcli at commit 64d1c6a (format 1)."""
    path = Path(__file__).parent / "data" / "format1_iter.h5"
    rec = read_iteration(path)
    assert rec.format_version == 1 and rec.n_frames == 6 and rec.frames_rgb.shape == (6, 24, 32, 3)
    assert rec.verdict_version == 0 and rec.frame_scores is None and rec.attrs["max_contact_index"] == 5
    assert verify_frames(path, every_frame=True) == 6
    want = make_record(n_frames=6, height=24, width=32, seed=3)
    np.testing.assert_array_equal(rec.frames_rgb, want.frames_rgb)
    np.testing.assert_array_equal(rec.background_rgb, want.background_rgb)


def test_format_1_can_still_be_written_for_benchmarks(tmp_path):
    rec = make_record(n_frames=3)
    rec.frame_scores = np.zeros(3, np.float32)
    path = write_iteration(tmp_path / "a.h5", rec, format_version=1)
    with h5py.File(path, "r") as h5:
        assert h5.attrs["format_version"] == 1 and "frame_scores" not in h5["verdict"]
        assert h5["gelsight/frames"].compression == "gzip"
    assert read_iteration(path).format_version == 1


def test_unknown_codec_or_version_is_refused(tmp_path):
    rec = make_record(n_frames=2)
    with pytest.raises(RecordingError, match="codec"):
        write_iteration(tmp_path / "a.h5", rec, frame_codec="zstd")
    with pytest.raises(RecordingError, match="version 7"):
        write_iteration(tmp_path / "b.h5", rec, format_version=7)

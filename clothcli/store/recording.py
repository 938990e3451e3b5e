"""One HDF5 file per gripping iteration (layout: schemas/recording.md): atomic write, typed read.

A file is written under a temporary name in its final folder, flushed, fsynced and renamed into place
(store/durable.py), so a crash leaves either the complete file or no file under the final name. Finished
files are never rewritten. GelSight frames are stored one frame per chunk and the background in one
chunk, by default uncompressed with HDF5's Fletcher-32 checksum (format 2; the codec was chosen by
measurement: bench/bench_codec.py and schemas/recording.md); `frame_codec="deflate"` compresses them
with the standard deflate filter instead, by a small thread pool (zlib releases the GIL) and HDF5's
direct chunk write. Either way any HDF5 reader reads the file without plugins. Format-1 files (deflate
frames, a background in many small chunks, no per-frame contact measure) are still read.
"""

from __future__ import annotations

import os
import zlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from clothcli import __version__
from clothcli.errors import RecordingError
from clothcli.store import durable

FORMAT_NAME = "clothcli-iteration"
FORMAT_VERSION = 2
SUPPORTED_FORMAT_VERSIONS = (1, 2)
# fletcher32: uncompressed with HDF5's standard Fletcher-32 checksum per chunk (damage is still detected);
# format 2's default: 9-15x faster to read than deflate level 1 (bench/bench_codec.py, schemas/recording.md)
FRAME_CODECS = ("fletcher32", "deflate")
DEFAULT_FRAME_CODEC = "fletcher32"
DEFAULT_DEFLATE_LEVEL = 1  # when frame_codec="deflate", and always in format 1
_H5_DEFLATE = 1  # HDF5 filter id of deflate (gzip)


@dataclass
class IterationRecord:
    """Everything one gripping iteration leaves behind. Arrays carry their units in their names."""

    garment_id: int
    session_id: str
    iteration_index: int
    rig_name: str
    sensor_id: str
    frames_rgb: np.ndarray  # uint8 (T, H, W, 3): GelSight frames during the closure
    frame_time_s: np.ndarray  # float64 (T,): seconds since the closure started
    gripper_width_mm: np.ndarray  # float32 (T,): opening width at each frame
    gripper_force_n: np.ndarray  # float32 (T,): grip force at each frame
    background_rgb: np.ndarray  # uint8 (H, W, 3): the sensor's no-contact frame
    depth_patch_m: np.ndarray  # float32 (P, P): world-frame heights around the grip point, NaN = unknown
    depth_patch_size_m: float  # side length of the square patch (0.11 m in the paper)
    grip_point_m: np.ndarray  # float64 (3,): the chosen grip point, world frame
    gripper_yaw_rad: float  # gripper yaw about z at the grip
    camera_K: np.ndarray  # float64 (3, 3)
    camera_T_cam_to_world: np.ndarray  # float64 (4, 4)
    contact: bool  # the automatic contact/success verdict
    contact_score: float  # the contact measure behind it
    outcome: str  # "contact", "no_contact", "slipped", "fault"
    started_at: str  # ISO 8601 UTC
    finished_at: str
    fps: float = 30.0
    fault_reason: str = ""
    candidates_m: np.ndarray | None = None  # float32 (N, 3): wrinkle candidates, world frame
    depth_image_m: np.ndarray | None = None  # float32 (H, W): the raw camera range image
    descent_z_m: float = float("nan")  # TCP height at the closure
    frame_scores: np.ndarray | None = None  # float32 (T,): the contact measure of each frame (judge_contact)
    verdict_version: int = 0  # perception.contact.VERDICT_VERSION that judged it; 0: no per-frame measure
    max_contact_index: int = -1  # frame of maximum contact by that verdict; -1: none or not stored
    format_version: int = FORMAT_VERSION  # the file's format version (set by the reader)
    clothcli_version: str = __version__
    attrs: dict[str, Any] = field(default_factory=dict)  # extra provenance (importer, policy, ...)

    @property
    def n_frames(self) -> int:
        return int(self.frames_rgb.shape[0])

    @property
    def iteration_id(self) -> str:
        return f"{self.session_id}/{self.iteration_index}"


def iteration_filename(iteration_index: int) -> str:
    return f"iter_{iteration_index:04d}.h5"


def _validate(rec: IterationRecord) -> None:
    f = rec.frames_rgb
    if f.dtype != np.uint8 or f.ndim != 4 or f.shape[-1] != 3:
        raise RecordingError(f"frames_rgb must be uint8 (T,H,W,3), got {f.dtype} {f.shape}")
    t = f.shape[0]
    for name in ("frame_time_s", "gripper_width_mm", "gripper_force_n"):
        if np.asarray(getattr(rec, name)).shape != (t,):
            raise RecordingError(f"{name} must have shape ({t},), got {np.asarray(getattr(rec, name)).shape}")
    if rec.background_rgb.dtype != np.uint8 or rec.background_rgb.shape != f.shape[1:]:
        if not (t == 0 and rec.background_rgb.ndim == 3):
            raise RecordingError(f"background_rgb must be uint8 {f.shape[1:]}, got {rec.background_rgb.shape}")
    if rec.frame_scores is not None and np.asarray(rec.frame_scores).shape != (t,):
        raise RecordingError(f"frame_scores must have shape ({t},), got {np.asarray(rec.frame_scores).shape}")


try:  # ISA-L writes the same zlib stream as zlib at levels 1-3, about five times faster
    from isal import isal_zlib as _isal_zlib
except ImportError:  # pragma: no cover - isal is a dependency; zlib is the fallback
    _isal_zlib = None


def _compress_frame(frame: np.ndarray, level: int) -> bytes:
    codec = _isal_zlib if _isal_zlib is not None and 1 <= level <= 3 else zlib
    return codec.compress(np.ascontiguousarray(frame).tobytes(), level)


def write_iteration(
    path: str | Path,
    rec: IterationRecord,
    deflate_level: int = DEFAULT_DEFLATE_LEVEL,
    workers: int = 2,
    frame_codec: str = DEFAULT_FRAME_CODEC,
    format_version: int = FORMAT_VERSION,
) -> Path:
    """Write `rec` to `path` atomically (store/durable.py). Refuses to overwrite a finished file.

    Writes outside the catalog (a recording exported, a benchmark); an iteration of a session enters the
    store with `Catalog.commit_iteration`, which writes through `write_iteration_file`.
    `format_version=1` writes the previous layout (for compatibility tests and benchmarks only).
    """
    _validate(rec)
    _Layout(frame_codec, deflate_level, format_version)  # an unknown codec or version: refused up front
    final = Path(path)
    if final.exists():
        raise RecordingError(f"{final} exists; finished iteration files are never rewritten")
    try:
        return durable.atomic_write(
            final, lambda tmp: write_iteration_file(tmp, rec, deflate_level, workers, frame_codec, format_version),
            replace=False)
    except FileExistsError:
        raise RecordingError(f"{final} exists; finished iteration files are never rewritten") from None


def write_iteration_file(path: str | Path, rec: IterationRecord, deflate_level: int = DEFAULT_DEFLATE_LEVEL,
                         workers: int = 2, frame_codec: str = DEFAULT_FRAME_CODEC,
                         format_version: int = FORMAT_VERSION) -> None:
    """The HDF5 content of `rec`, written to `path` as it is (the temporary name of a durable write)."""
    _validate(rec)
    layout = _Layout(frame_codec, deflate_level, format_version)
    with h5py.File(path, "w", libver=("v110", "latest")) as h5:
        _write_into(h5, rec, layout, workers)
        h5.flush()


@dataclass(frozen=True)
class _Layout:
    """How the GelSight images are stored: format 2 (checksummed or deflate, background one chunk) or 1."""

    frame_codec: str
    level: int
    version: int

    def __post_init__(self) -> None:
        if self.version not in SUPPORTED_FORMAT_VERSIONS:
            raise RecordingError(f"cannot write recording format version {self.version}")
        if self.frame_codec not in FRAME_CODECS:
            raise RecordingError(f"frame codec {self.frame_codec!r}: choose one of {', '.join(FRAME_CODECS)}")

    @property
    def deflate(self) -> bool:
        return self.version == 1 or self.frame_codec == "deflate"

    def filters(self) -> dict[str, Any]:
        return {"compression": "gzip", "compression_opts": self.level} if self.deflate else {"fletcher32": True}


def _write_into(h5: h5py.File, rec: IterationRecord, layout: _Layout, workers: int) -> None:
    level = layout.level
    h5.attrs.update({
        "format": FORMAT_NAME,
        "format_version": layout.version,
        "clothcli_version": rec.clothcli_version,
        "garment_id": int(rec.garment_id),
        "session_id": rec.session_id,
        "iteration_index": int(rec.iteration_index),
        "rig_name": rec.rig_name,
        "started_at": rec.started_at,
        "finished_at": rec.finished_at,
        "outcome": rec.outcome,
        "fault_reason": rec.fault_reason,
    })
    for key, value in rec.attrs.items():
        h5.attrs[f"x_{key}"] = value
    gs = h5.create_group("gelsight")
    gs.attrs.update({"sensor_id": rec.sensor_id, "fps": float(rec.fps)})
    t, height, width, _ = rec.frames_rgb.shape
    # maxshape's unlimited first axis lets a zero-frame iteration (a fault before the closure) keep the
    # same one-frame chunks: HDF5 refuses a chunk larger than a fixed-size dataset.
    frames = gs.create_dataset(
        "frames", shape=rec.frames_rgb.shape, maxshape=(None, height, width, 3), dtype=np.uint8,
        chunks=(1, max(height, 1), max(width, 1), 3), **layout.filters(),
    )
    frames.attrs["unit"] = "8-bit RGB"
    if t and layout.deflate:
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            blobs = pool.map(lambda fr: _compress_frame(fr, level), rec.frames_rgb)
            for i, blob in enumerate(blobs):
                frames.id.write_direct_chunk((i, 0, 0, 0), blob, filter_mask=0)
    elif t:
        frames[...] = rec.frames_rgb
    gs.create_dataset("time_s", data=np.asarray(rec.frame_time_s, np.float64))
    if layout.version == 1:  # h5py's automatic chunking: 48 chunks of (120, 160, 1) at 640x480
        gs.create_dataset("background", data=rec.background_rgb, compression="gzip", compression_opts=level)
    else:  # one chunk: the whole no-contact frame is one read
        bg = np.asarray(rec.background_rgb)
        gs.create_dataset("background", data=bg, chunks=tuple(max(n, 1) for n in bg.shape), **layout.filters())
    gr = h5.create_group("gripper")
    gr.create_dataset("width_mm", data=np.asarray(rec.gripper_width_mm, np.float32))
    gr.create_dataset("force_n", data=np.asarray(rec.gripper_force_n, np.float32))
    dp = h5.create_group("depth")
    patch = dp.create_dataset("patch_m", data=np.asarray(rec.depth_patch_m, np.float32), compression="gzip")
    patch.attrs["size_m"] = float(rec.depth_patch_size_m)
    n = max(int(np.asarray(rec.depth_patch_m).shape[0]), 1)
    patch.attrs["pixel_m"] = float(rec.depth_patch_size_m) / n
    if rec.candidates_m is not None:
        dp.create_dataset("candidates_m", data=np.asarray(rec.candidates_m, np.float32).reshape(-1, 3))
    if rec.depth_image_m is not None:
        dp.create_dataset("image_m", data=np.asarray(rec.depth_image_m, np.float32), compression="gzip",
                          compression_opts=level, shuffle=True)
    cam = h5.create_group("camera")
    cam.create_dataset("K", data=np.asarray(rec.camera_K, np.float64).reshape(3, 3))
    cam.create_dataset("T_cam_to_world", data=np.asarray(rec.camera_T_cam_to_world, np.float64).reshape(4, 4))
    grip = h5.create_group("grip")
    grip.create_dataset("point_m", data=np.asarray(rec.grip_point_m, np.float64).reshape(3))
    grip.attrs["yaw_rad"] = float(rec.gripper_yaw_rad)
    grip.attrs["descent_z_m"] = float(rec.descent_z_m)
    verdict = h5.create_group("verdict")
    verdict.attrs["contact"] = bool(rec.contact)
    verdict.attrs["contact_score"] = float(rec.contact_score)
    if layout.version >= 2:
        verdict.attrs["max_contact_index"] = int(rec.max_contact_index)
        verdict.attrs["verdict_version"] = int(rec.verdict_version if rec.frame_scores is not None else 0)
        if rec.frame_scores is not None:
            verdict.create_dataset("frame_scores", data=np.asarray(rec.frame_scores, np.float32))


def _open(path: Path) -> h5py.File:
    # the open is on the direct training loader's path: one stat and one lookup per attribute, no more
    try:
        h5 = h5py.File(path, "r")
    except OSError:
        if not path.exists():
            raise RecordingError(f"{path}: no such recording") from None
        raise RecordingError(f"{path}: not a readable HDF5 file (corrupt or truncated)") from None
    attrs = h5.attrs
    fmt = _attr(attrs, "format", None)
    if fmt != FORMAT_NAME:
        h5.close()
        raise RecordingError(f"{path}: not a clothcli iteration file (format attribute {fmt!r})")
    version = int(_attr(attrs, "format_version", -1))
    if version not in SUPPORTED_FORMAT_VERSIONS:
        h5.close()
        raise RecordingError(
            f"{path}: recording format version {version} is not supported by this clothcli "
            f"(reads {', '.join(map(str, SUPPORTED_FORMAT_VERSIONS))}); upgrade clothcli"
        )
    return h5


def _attr(attrs, name: str, default: Any) -> Any:
    try:
        return attrs[name]
    except KeyError:
        return default


def open_iteration(path: str | Path) -> h5py.File:
    """Open a recording for lazy reading (e.g. single frames in a DataLoader worker), format-checked."""
    return _open(Path(path))


def read_iteration(path: str | Path, frames: bool = True) -> IterationRecord:
    """Read a whole iteration into a typed record; `frames=False` skips the video (metadata only)."""
    p = Path(path)
    h5 = _open(p)
    try:
        return _read_from(h5, frames)
    except (KeyError, OSError, ValueError, RuntimeError, TypeError) as exc:
        raise RecordingError(f"{p}: damaged recording ({exc})") from None
    finally:
        h5.close()


def frame_count(path: str | Path) -> int:
    """How many GelSight frames the file holds, without decoding any (read_iteration(frames=False) gives 0)."""
    p = Path(path)
    h5 = _open(p)
    try:
        return int(h5["gelsight/frames"].shape[0])
    except (KeyError, OSError, ValueError, RuntimeError) as exc:
        raise RecordingError(f"{p}: damaged recording ({exc})") from None
    finally:
        h5.close()


def verify_frames(path: str | Path, every_frame: bool = False) -> int:
    """Decode the first and last frame (truncation shows there), or every frame; returns the frame count.

    Raises RecordingError when a chunk is missing or does not decompress.
    """
    p = Path(path)
    h5 = _open(p)
    try:
        frames = h5["gelsight/frames"]
        n = int(frames.shape[0])
        indices = range(n) if every_frame else sorted({0, n - 1} if n else set())
        for i in indices:
            frames[i]
        h5["gelsight/background"][()]
        return n
    except (KeyError, OSError, ValueError, RuntimeError) as exc:
        raise RecordingError(f"{p}: damaged recording ({exc})") from None
    finally:
        h5.close()


@dataclass(frozen=True)
class StoredContact:
    """The per-frame contact measure a recording carries (format 2), and the verdict version behind it."""

    verdict_version: int  # 0: none stored (format 1, or written without it)
    max_contact_index: int
    n_frames: int
    frame_scores: np.ndarray | None


def stored_contact(h5: h5py.File) -> StoredContact:
    """Read from an open recording without decoding any frame."""
    n = int(h5["gelsight/frames"].shape[0])
    verdict = h5["verdict"]
    version = int(verdict.attrs.get("verdict_version", 0))
    scores = verdict["frame_scores"][()] if "frame_scores" in verdict else None
    if scores is None or len(scores) != n:
        return StoredContact(0, -1, n, None)
    return StoredContact(version, int(verdict.attrs.get("max_contact_index", -1)), n, scores)


class RawChunks:
    """Reads the one-chunk frames and the background of a checksummed (format-2 default) recording straight
    from their chunks: 5-8x faster than HDF5's checked read. Without the Fletcher-32 check for readers that
    have already read each chunk once checked, e.g. training without the cache after its probe pass;
    `verified` checks each chunk's sum itself. Other layouts are read through HDF5 as usual.

    `open` goes through h5py's low-level API: no format-attribute reads, no high-level group lookups
    (0.25 against 0.7 ms a file, most of a small frame's first-epoch cost); the probe pass checked the
    attributes of this same file."""

    def __init__(self, frames: h5py.h5d.DatasetID, background: h5py.h5d.DatasetID, close=None,
                 checked: bool = False):
        self._close, self.checked = close, checked
        self.frames, self.background_ds = frames, background
        self.raw = all(_checksum_only(ds) for ds in (frames, background))
        self._frame_shape = frames.shape[1:]
        self._frame_bytes = int(np.prod(self._frame_shape))

    @classmethod
    def open(cls, path: str | Path) -> RawChunks:
        """Open `path` read-only for its frames and background (KeyError / OSError when it has none)."""
        file_id = h5py.h5f.open(str(path).encode(), h5py.h5f.ACC_RDONLY, _strong_close_fapl())
        try:
            return cls(h5py.h5d.open(file_id, b"gelsight/frames"), h5py.h5d.open(file_id, b"gelsight/background"),
                       file_id.close)
        except BaseException:
            file_id.close()
            raise

    @classmethod
    def verified(cls, h5: h5py.File) -> RawChunks:
        """Every chunk's checksum checked, as HDF5 checks it (e.g. inference, or a file changed since it was
        probed), here after a raw read: 3x faster than HDF5's own checked read of a large frame, whose
        fresh buffer per read costs a page fault per 4 kB."""
        return cls(h5["gelsight/frames"].id, h5["gelsight/background"].id, h5.close, checked=True)

    def frame(self, i: int, scratch: np.ndarray | None = None) -> np.ndarray:
        """Frame `i`; with `scratch` (a uint8 buffer of `scratch_bytes`) a view into it, valid until its next
        use: a reader that resizes each frame at once allocates nothing (a fresh 0.2-1 MB buffer a frame
        costs page faults)."""
        if not self.raw:
            return h5py.Dataset(self.frames)[int(i)]
        return self._chunk(self.frames, (int(i), 0, 0, 0), self._frame_shape, scratch)

    def background(self, scratch: np.ndarray | None = None) -> np.ndarray:
        if not self.raw:
            return h5py.Dataset(self.background_ds)[()]
        shape = self.background_ds.shape
        return self._chunk(self.background_ds, (0,) * len(shape), shape, scratch)

    @property
    def scratch_bytes(self) -> int:
        """A buffer that holds any of this file's chunks: the image and its Fletcher-32 checksum."""
        return max(self._frame_bytes, int(np.prod(self.background_ds.shape))) + _FLETCHER32_BYTES

    def _chunk(self, ds: h5py.h5d.DatasetID, offset: tuple, shape: tuple, scratch: np.ndarray | None) -> np.ndarray:
        count = int(np.prod(shape))
        if scratch is not None and len(scratch) >= count + _FLETCHER32_BYTES:
            filter_mask, blob = ds.read_direct_chunk(offset, out=scratch)
        else:
            filter_mask, blob = ds.read_direct_chunk(offset)
        chunk = np.frombuffer(blob, np.uint8, count=count + _FLETCHER32_BYTES * (not filter_mask))
        if self.checked and not filter_mask and not fletcher32_matches(chunk):
            what = "the background" if ds is self.background_ds else f"frame {offset[0]}"
            raise OSError(f"Fletcher-32 checksum mismatch in {what} (damaged data)")
        return chunk[:count].reshape(shape)

    def close(self) -> None:
        if self._close is not None:
            self._close()  # a strong close: the dataset ids with it


class ImageChunks:
    """A recording's frames and background read as plain bytes at the file offsets `image_chunk_offsets`
    gave (os.pread: no HDF5 open at all). Why: HDF5 allocates ~0.5 MB of metadata cache per open file, so
    an open kept for later epochs costs ~0.4 ms, as much as a small frame's whole preprocessing. Valid only
    for the file that was measured (the caller compares its size and modification time) and, as RawChunks,
    without the Fletcher-32 check the measuring pass did."""

    def __init__(self, path: str | Path, image_shape: tuple[int, ...], offsets: list[int], first_frame: int):
        self.image_shape, self.offsets, self.first_frame = tuple(image_shape), list(offsets), int(first_frame)
        self.scratch_bytes = int(np.prod(self.image_shape))
        self._fd = os.open(path, os.O_RDONLY)

    def frame(self, i: int, scratch: np.ndarray | None = None) -> np.ndarray:
        k = int(i) - self.first_frame + 1
        if not 1 <= k < len(self.offsets):
            raise KeyError(f"frame {i} is outside the frames measured ({self.first_frame}.."
                           f"{self.first_frame + len(self.offsets) - 2})")
        return self._read(self.offsets[k], scratch)

    def background(self, scratch: np.ndarray | None = None) -> np.ndarray:
        return self._read(self.offsets[0], scratch)

    def _read(self, offset: int, scratch: np.ndarray | None) -> np.ndarray:
        n = self.scratch_bytes
        if scratch is not None and len(scratch) >= n:
            got = os.preadv(self._fd, [memoryview(scratch)[:n]], offset)
            data = scratch
        else:
            data = os.pread(self._fd, n, offset)
            got = len(data)
        if got != n:
            raise OSError(f"truncated: {got} of {n} bytes of an image at byte {offset}")
        return np.frombuffer(data, np.uint8, count=n).reshape(self.image_shape)

    def close(self) -> None:
        os.close(self._fd)


def image_chunk_offsets(h5: h5py.File, first: int, last: int) -> list[int] | None:
    """File offsets of the background's chunk, then of frames first..last, where every image is one chunk
    stored raw (Fletcher-32 its only filter, as format 2 writes by default); None for any other layout."""
    frames, background = h5["gelsight/frames"].id, h5["gelsight/background"].id
    if not (_checksum_only(frames) and _checksum_only(background)) or background.shape != frames.shape[1:]:
        return None
    infos = [background.get_chunk_info(0)] + [frames.get_chunk_info_by_coord((i, 0, 0, 0))
                                              for i in range(first, last + 1)]
    if any(info.byte_offset is None or info.filter_mask for info in infos):
        return None
    return [int(info.byte_offset) for info in infos]


_FLETCHER32_BYTES = 4  # the checksum a Fletcher-32 chunk stores after its data
_FLETCHER_BLOCK = 1024  # 16-bit words per row of the block sums below (a row's sum fits 32 bits)


def fletcher32_matches(chunk: np.ndarray) -> bool:
    """HDF5's Fletcher-32 check of one raw chunk: its data, then the checksum (little-endian), as the
    filter stores it. HDF5 sums big-endian 16-bit words (an odd last byte padded) with end-around carries,
    i.e. sum1 = Σ w_i and sum2 = Σ (n - i) w_i modulo 65535, which are compared here (HDF5 also accepts
    the byte-swapped checksum of its 1.6 releases). Computed from row and column sums of the words in
    blocks: exact integers, ~0.25 ms for a 640x480 frame."""
    data, stored = chunk[:-_FLETCHER32_BYTES], int.from_bytes(chunk[-_FLETCHER32_BYTES:].tobytes(), "little")
    if len(data) % 2:
        data = np.concatenate([data, np.zeros(1, np.uint8)])
    words = data.view(np.uint16)  # native little-endian: a big-endian word is 256x it (mod 65535, as 65536 = 1)
    n = len(words)
    rows_n = min(n // _FLETCHER_BLOCK, 65536)  # a column's sum of up to 65536 words fits 32 bits too
    block = words[: rows_n * _FLETCHER_BLOCK].reshape(rows_n, _FLETCHER_BLOCK)
    rows, cols = block.sum(1, dtype=np.uint32).astype(np.int64), block.sum(0, dtype=np.uint32).astype(np.int64)
    tail = words[rows_n * _FLETCHER_BLOCK:].astype(np.int64)
    first = rows_n * _FLETCHER_BLOCK
    sum1 = int(rows.sum()) + int(tail.sum())
    sum2 = (int(rows @ (n - _FLETCHER_BLOCK * np.arange(rows_n, dtype=np.int64)))
            - int(cols @ np.arange(_FLETCHER_BLOCK, dtype=np.int64))
            + int(tail @ (n - first - np.arange(len(tail), dtype=np.int64))))
    sum1, sum2 = sum1 * 256 % 65535, sum2 * 256 % 65535
    swapped = ((stored & 0xFF00FF00) >> 8) | ((stored & 0x00FF00FF) << 8)  # bytes swapped within each half
    return any((v & 0xFFFF) % 65535 == sum1 and (v >> 16) % 65535 == sum2 for v in (stored, swapped))


_FAPL: list = []


def _strong_close_fapl():
    """A file-access list whose close also closes the file's open objects (as h5py.File.close does)."""
    if not _FAPL:
        fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
        fapl.set_fclose_degree(h5py.h5f.CLOSE_STRONG)
        _FAPL.append(fapl)
    return _FAPL[0]


def _checksum_only(ds: h5py.h5d.DatasetID) -> bool:
    """One uint8 chunk per image, and Fletcher-32 its only filter (read from the creation property list)."""
    plist = ds.get_create_plist()
    if plist.get_layout() != h5py.h5d.CHUNKED or ds.dtype != np.uint8:
        return False
    if tuple(plist.get_chunk())[-3:] != tuple(ds.shape[-3:]):
        return False
    return plist.get_nfilters() == 1 and plist.get_filter(0)[0] == h5py.h5z.FILTER_FLETCHER32


def attr_text(value: Any) -> str:
    """An HDF5 string attribute as text (h5py gives bytes or str, by how it was written)."""
    return value.decode() if isinstance(value, bytes) else str(value)


def _read_from(h5: h5py.File, frames: bool) -> IterationRecord:
    a = h5.attrs
    gs, dp = h5["gelsight"], h5["depth"]
    frame_ds = gs["frames"]
    frames_rgb = frame_ds[()] if frames else np.zeros((0, *frame_ds.shape[1:]), np.uint8)
    extra = {k[2:]: (v.decode() if isinstance(v, bytes) else v) for k, v in a.items() if k.startswith("x_")}
    contact = stored_contact(h5)
    return IterationRecord(
        garment_id=int(a["garment_id"]),
        session_id=attr_text(a["session_id"]),
        iteration_index=int(a["iteration_index"]),
        rig_name=attr_text(a["rig_name"]),
        sensor_id=attr_text(gs.attrs["sensor_id"]),
        frames_rgb=frames_rgb,
        frame_time_s=gs["time_s"][()],
        gripper_width_mm=h5["gripper/width_mm"][()],
        gripper_force_n=h5["gripper/force_n"][()],
        background_rgb=gs["background"][()],
        depth_patch_m=dp["patch_m"][()],
        depth_patch_size_m=float(dp["patch_m"].attrs["size_m"]),
        grip_point_m=h5["grip/point_m"][()],
        gripper_yaw_rad=float(h5["grip"].attrs["yaw_rad"]),
        camera_K=h5["camera/K"][()],
        camera_T_cam_to_world=h5["camera/T_cam_to_world"][()],
        contact=bool(h5["verdict"].attrs["contact"]),
        contact_score=float(h5["verdict"].attrs["contact_score"]),
        outcome=attr_text(a["outcome"]),
        started_at=attr_text(a["started_at"]),
        finished_at=attr_text(a["finished_at"]),
        fps=float(gs.attrs.get("fps", 30.0)),
        fault_reason=attr_text(a.get("fault_reason", "")),
        candidates_m=dp["candidates_m"][()] if "candidates_m" in dp else None,
        depth_image_m=dp["image_m"][()] if "image_m" in dp else None,
        descent_z_m=float(h5["grip"].attrs.get("descent_z_m", float("nan"))),
        clothcli_version=attr_text(a.get("clothcli_version", "")),
        attrs=extra,
        frame_scores=contact.frame_scores,
        verdict_version=contact.verdict_version,
        max_contact_index=contact.max_contact_index,
        format_version=int(a["format_version"]),
    )


def is_partial(path: Path) -> bool:
    """A temporary file of a write in progress or interrupted (store/durable.py names them)."""
    return durable.is_temp(path)

"""The decoded training cache: what a network reads of each recording, decoded and resized once.

An epoch then reads only a uint8 memory map (no HDF5 open, no decode, no resize), so a loader core feeds
thousands of images a second. Per recording it holds, for the image network, the max-contact frame and
the background; for the video network every frame the 9-frame selection can reach (training jitter
included) and the background; for the depth network the network's depth input (float32). All resized to
the network's input.

Where: `DATA/cache/<kind>-<h>x<w>-<key>/` (`$CLOTHCLI_CACHE` moves it; a dataset folder that is not
writable falls back to `~/.cache/clothcli/`). `<key>` hashes the preprocessing (cache layout, input
size, frame window, contact-verdict version, markers removed or kept), so another preprocessing gets its
own folder. Inside: `frames.u8` (rows of (3, h, w) uint8) or `depth.f32`, and `index.json`: per recording its
path, its size and modification time (finished recordings are never rewritten, so these change exactly when the
content does), its rows, frame count and max-contact frame, or why it is unreadable; an index-only cache (training
straight from the recordings) also holds where each raw-chunk image lies in its file. A recording that
is new or changed is added on the next build; the rest is reused. Builds append and then replace the
index atomically under a lock, so an interrupted build keeps what it finished and two builds never mix.

The max-contact frame comes from the recording's stored per-frame contact measure (format 2, judged by
the current `VERDICT_VERSION`); only recordings without it are judged here, once.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.errors import ClothError, RecordingError
from clothcli.learn.options import LEGACY_MARKERS, check_markers
from clothcli.learn.preprocess import depth_input, tactile_frame
from clothcli.perception.contact import VERDICT_VERSION, judge_contact
from clothcli.perception.frames import DEFAULT_STEP_FRAMES, SEQUENCE_LENGTH
from clothcli.perception.markers import REMOVAL_VERSION
from clothcli.store import durable
from clothcli.store.recording import image_chunk_offsets, open_iteration, stored_contact

CACHE_LAYOUT = 2  # 2: image rows channel-first (3, h, w), the network's layout: no transpose per epoch
CACHE_ENV = "CLOTHCLI_CACHE"
INDEX_FILE = "index.json"
KINDS = ("image", "video", "depth")
# the earliest frame the video selection reaches: 9 frames at up to step+1 apart, ending up to 1 frame early
VIDEO_WINDOW_FRAMES = (SEQUENCE_LENGTH - 1) * (DEFAULT_STEP_FRAMES + 1) + 1
_SAVE_EVERY = 256  # recordings between index saves during a build (an interrupted build keeps them)
_READ_ERRORS = (RecordingError, KeyError, OSError, ValueError, RuntimeError, TypeError)


def kind_of(network: str) -> str:
    return {"tactile": "image", "video": "video", "depth": "depth"}[network]


@dataclass(frozen=True)
class CacheSpec:
    """What is cached: `kind` (image / video / depth) at the network's input size. `arrays=False` keeps
    only the index (the max-contact frame and readability), for training straight from the recordings."""

    kind: str
    input_hw: tuple[int, int]
    arrays: bool = True
    markers: str = LEGACY_MARKERS  # tactile frames: "remove" the printed dots before resizing, or "keep" them

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ClothError(f"cache kind {self.kind!r}: choose one of {', '.join(KINDS)}")
        check_markers(self.markers)

    @classmethod
    def for_network(cls, network: str, input_hw: tuple[int, int], arrays: bool = True,
                    markers: str = LEGACY_MARKERS) -> CacheSpec:
        """The depth network's input is square, of the side of the arch's input height (and has no markers)."""
        kind = kind_of(network)
        hw = (int(input_hw[0]), int(input_hw[0])) if kind == "depth" else (int(input_hw[0]), int(input_hw[1]))
        return cls(kind, hw, arrays, LEGACY_MARKERS if kind == "depth" else markers)

    @property
    def key(self) -> str:
        doc = {"layout": CACHE_LAYOUT, "kind": self.kind, "hw": list(self.input_hw), "arrays": self.arrays,
               "verdict": VERDICT_VERSION if self.kind != "depth" else 0,
               "window": VIDEO_WINDOW_FRAMES if self.kind == "video" else 0}
        if not self.arrays:
            doc["chunks"] = 1  # the index holds each raw-chunk recording's image offsets
        if self.markers != LEGACY_MARKERS:  # (caches of the frames as recorded keep the key they had)
            doc["markers"] = [self.markers, REMOVAL_VERSION]
        return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:12]

    @property
    def folder_name(self) -> str:
        h, w = self.input_hw
        return f"{self.kind}-{h}x{w}{'' if self.arrays else '-index'}-{self.key}"

    @property
    def row_shape(self) -> tuple[int, ...]:
        h, w = self.input_hw
        return (1, h, w) if self.kind == "depth" else (3, h, w)

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(np.float32) if self.kind == "depth" else np.dtype(np.uint8)

    @property
    def data_file(self) -> str:
        return "depth.f32" if self.kind == "depth" else "frames.u8"


def cache_root(data_root: Path) -> Path:
    """Where caches live: $CLOTHCLI_CACHE, else DATA/cache, else (read-only dataset) ~/.cache/clothcli/<id>."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    root = Path(data_root)
    if os.access(root, os.W_OK) or not root.exists():
        return root / "cache"
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "clothcli" / hashlib.sha256(str(root.resolve()).encode()).hexdigest()[:12]


def stamp(path: Path) -> list[int]:
    st = path.stat()
    return [int(st.st_size), int(st.st_mtime_ns)]


# ---- what one recording gives: worked out in loader worker processes ---------------------------------

@dataclass
class Prepared:
    path: str
    stamp: list[int] | None
    n_frames: int = 0
    max_contact: int = -1
    start: int = 0  # first frame index of the cached window
    scanned: bool = False  # the contact measure was computed here (the recording had none, or an old one)
    arrays: np.ndarray | None = None  # rows to cache: frames of the window then the background, or depth input
    error: str = ""
    image_shape: list[int] = field(default_factory=list)  # index only: (H, W, 3) of a raw-chunk recording,
    chunks: list[int] = field(default_factory=list)  # and its background's then the window's frames' offsets


def contact_measure_of(h5) -> tuple[np.ndarray, int]:
    """(touched share per frame, max-contact frame) of an open recording: the stored measure where it is the
    current verdict's, else measured here (`max_contact_of` picks the same frame)."""
    stored = stored_contact(h5)
    if stored.verdict_version == VERDICT_VERSION and stored.max_contact_index >= 0:
        return stored.frame_scores, stored.max_contact_index
    verdict = judge_contact(h5["gelsight/frames"][()], h5["gelsight/background"][()])
    return verdict.frame_scores, max(verdict.max_contact_index, 0)


def max_contact_of(h5) -> tuple[int, int, bool, np.ndarray | None]:
    """(max-contact frame, frame count, scanned, all frames if they had to be decoded) of an open recording."""
    stored = stored_contact(h5)
    if stored.verdict_version == VERDICT_VERSION and stored.max_contact_index >= 0:
        return stored.max_contact_index, stored.n_frames, False, None
    frames = h5["gelsight/frames"][()]
    verdict = judge_contact(frames, h5["gelsight/background"][()])
    return max(verdict.max_contact_index, 0), len(frames), True, frames


def window(kind: str, max_contact: int) -> tuple[int, int]:
    """[first, last] frame the network can read for this max-contact frame."""
    if kind == "video":
        return max(0, max_contact - VIDEO_WINDOW_FRAMES), max_contact
    return max_contact, max_contact


def prepare(root: Path, rel: str, spec: CacheSpec) -> Prepared:
    """Read (and check) what the network needs of one recording; never raises for a bad file."""
    path = Path(root) / rel
    try:
        out = Prepared(rel, stamp(path))
        with open_iteration(path) as h5:
            if spec.kind == "depth":
                x = depth_input(h5["depth/patch_m"][()], spec.input_hw[0])
                out.arrays = x[None] if spec.arrays else None
                return out
            m, n, scanned, frames = max_contact_of(h5)
            if n <= 0:
                raise RecordingError(f"{rel}: no GelSight frames")
            out.n_frames, out.max_contact, out.scanned = n, m, scanned
            out.start, last = window(spec.kind, m)
            ds = h5["gelsight/frames"]
            chosen = frames[out.start:last + 1] if frames is not None else [ds[i] for i in range(out.start, last + 1)]
            background = h5["gelsight/background"][()]
            if not spec.arrays:  # reading straight from the recordings: where its images lie in the file
                offsets = image_chunk_offsets(h5, out.start, last)
                if offsets is not None:
                    out.image_shape, out.chunks = list(background.shape), offsets
            else:
                rows = np.stack([tactile_frame(f, spec.input_hw, spec.markers) for f in chosen]
                                + [tactile_frame(background, spec.input_hw, spec.markers)])
                out.arrays = rows.transpose(0, 3, 1, 2)  # channel-first, as the network reads it
            return out
    except FileNotFoundError:
        return Prepared(rel, None, error="no such recording (the catalog lists it; `clothcli data check`)")
    except RecordingError as exc:  # already names the file
        text = str(exc)
        return Prepared(rel, stamp_or_none(path), error=text.split(": ", 1)[1] if text.startswith(str(path)) else text)
    except _READ_ERRORS as exc:  # h5py: a chunk that fails its checksum or does not decode
        return Prepared(rel, stamp_or_none(path), error=f"damaged recording ({exc})")


def stamp_or_none(path: Path) -> list[int] | None:
    try:
        return stamp(path)
    except OSError:
        return None


class _PrepareSet:
    """A map-style dataset (torch's DataLoader runs it on worker processes)."""

    def __init__(self, root: Path, paths: list[str], spec: CacheSpec):
        self.root, self.paths, self.spec = Path(root), paths, spec

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> Prepared:
        return prepare(self.root, self.paths[i], self.spec)


def _as_is(item):
    return item


# ---- the cache on disk --------------------------------------------------------------------------------

@dataclass
class Entry:
    stamp: list[int] | None
    row: int = -1  # first row in the data file
    count: int = 0  # rows: the window's frames then the background (1 for depth)
    n_frames: int = 0
    max_contact: int = -1
    start: int = 0
    scanned: bool = False
    error: str = ""
    image_shape: list[int] = field(default_factory=list)  # see Prepared
    chunks: list[int] = field(default_factory=list)

    def to_list(self) -> list:
        return [self.stamp, self.row, self.count, self.n_frames, self.max_contact, self.start, int(self.scanned),
                self.error, self.image_shape, self.chunks]

    @classmethod
    def from_list(cls, v: list) -> Entry:
        shape, chunks = (v[8], v[9]) if len(v) > 9 else ([], [])  # (an index written before they were)
        return cls(v[0], int(v[1]), int(v[2]), int(v[3]), int(v[4]), int(v[5]), bool(v[6]), str(v[7]),
                   [int(x) for x in shape], [int(x) for x in chunks])


@dataclass
class BuildReport:
    folder: Path
    recordings: int = 0
    reused: int = 0
    added: int = 0
    scanned: int = 0  # recordings whose contact measure had to be computed (no stored, current measure)
    unreadable: list[tuple[str, str]] = field(default_factory=list)
    bytes: int = 0


class FrameCache:
    """One cache folder: the index and the memory-mapped rows."""

    def __init__(self, folder: Path, spec: CacheSpec):
        self.folder, self.spec = Path(folder), spec
        self.entries: dict[str, Entry] = {}
        self.rows = 0
        self._load()

    @classmethod
    def for_dataset(cls, data_root: Path, spec: CacheSpec) -> FrameCache:
        return cls(cache_root(data_root) / spec.folder_name, spec)

    @property
    def index_path(self) -> Path:
        return self.folder / INDEX_FILE

    @property
    def data_path(self) -> Path:
        return self.folder / self.spec.data_file

    @property
    def row_bytes(self) -> int:
        return int(np.prod(self.spec.row_shape)) * self.spec.dtype.itemsize

    def _load(self) -> None:
        try:
            doc = json.loads(self.index_path.read_text())
            if doc.get("key") != self.spec.key:
                return
            self.entries = {k: Entry.from_list(v) for k, v in doc["entries"].items()}
            self.rows = int(doc["rows"])
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            self.entries, self.rows = {}, 0  # no cache, or a damaged index: rebuilt, never trusted

    def _save(self) -> None:
        doc = {"key": self.spec.key, "kind": self.spec.kind, "input_hw": list(self.spec.input_hw),
               "arrays": self.spec.arrays, "markers": self.spec.markers, "verdict_version": VERDICT_VERSION,
               "rows": self.rows, "row_shape": list(self.spec.row_shape), "dtype": self.spec.dtype.name,
               "entries": {k: e.to_list() for k, e in self.entries.items()}}
        durable.write_text(self.index_path, json.dumps(doc))

    def stale(self, root: Path, paths: list[str]) -> list[str]:
        """Paths not cached yet, or whose file changed since (a missing file counts as changed)."""
        out = []
        for rel in paths:
            entry = self.entries.get(rel)
            if entry is None or entry.stamp != stamp_or_none(Path(root) / rel):
                out.append(rel)
        return out

    def build(self, root: Path, paths: list[str], workers: int = 0, progress=None) -> BuildReport:
        """Add every recording of `paths` that is new or changed; reuse the rest."""
        import torch

        from clothcli.learn.datasets import Loader, worker_init

        paths = sorted(set(paths))
        report = BuildReport(self.folder, recordings=len(paths))
        self.folder.mkdir(parents=True, exist_ok=True)
        with _locked(self.folder / ".lock"):
            self._load()  # another process may have added to it while we waited
            todo = self.stale(root, paths)
            report.reused = len(paths) - len(todo)
            if todo:
                # its own generator: building a cache must not move torch's global RNG (see make_loader)
                loader = Loader(_PrepareSet(root, todo, self.spec), batch_size=None, num_workers=workers,
                                collate_fn=_as_is, worker_init_fn=worker_init,
                                generator=torch.Generator().manual_seed(0))
                what = f"cache {self.spec.kind} {self.spec.input_hw[0]}x{self.spec.input_hw[1]}"
                task = progress.add_task(what, total=len(todo)) if progress is not None else None
                with self._appender() as append:
                    for done, item in enumerate(loader, 1):
                        self._add(item, append)
                        if progress is not None:
                            progress.advance(task)
                        if done % _SAVE_EVERY == 0:
                            append.flush()
                            self._save()
                self._save()
            report.added = len(todo)
        added = set(todo)
        for rel in paths:
            entry = self.entries[rel]
            if entry.error:
                report.unreadable.append((rel, entry.error))
            report.scanned += int(entry.scanned and rel in added)
        report.bytes = self.rows * self.row_bytes
        return report

    @contextmanager
    def _appender(self) -> Iterator[Any]:
        mode = "r+b" if self.data_path.exists() else "w+b"
        with open(self.data_path, mode) as fh:
            fh.seek(self.rows * self.row_bytes)
            fh.truncate()  # rows past the index are an interrupted build's: overwritten
            try:
                yield fh
            finally:
                fh.flush()
                os.fsync(fh.fileno())

    def _add(self, item: Prepared, fh) -> None:
        entry = Entry(item.stamp, n_frames=item.n_frames, max_contact=item.max_contact, start=item.start,
                      scanned=item.scanned, error=item.error, image_shape=item.image_shape, chunks=item.chunks)
        if item.arrays is not None and not item.error:
            data = np.ascontiguousarray(item.arrays, self.spec.dtype)
            assert data.shape[1:] == self.spec.row_shape, (data.shape, self.spec.row_shape)
            fh.write(data.tobytes())
            entry.row, entry.count = self.rows, len(data)
            self.rows += len(data)
        self.entries[item.path] = entry

    def rows_map(self) -> Rows:
        """All rows, memory-mapped read-only on first use in each process (shared by forked loader
        workers; a spawned worker maps the file itself instead of receiving a pickled copy)."""
        return Rows(self.data_path, (self.rows, *self.spec.row_shape), self.spec.dtype)

    def disk_bytes(self) -> int:
        return sum(p.stat().st_size for p in self.folder.glob("*") if p.is_file())


class Rows:
    """A lazily opened read-only memory map of a cache's rows; indexing returns ndarrays."""

    def __init__(self, path: Path, shape: tuple[int, ...], dtype: np.dtype):
        self.path, self.shape, self.dtype = Path(path), tuple(shape), np.dtype(dtype)
        self._map: np.ndarray | None = None

    def _array(self) -> np.ndarray:
        if self._map is None:
            self._map = (np.zeros(self.shape, self.dtype) if self.shape[0] == 0 else
                         np.memmap(self.path, dtype=self.dtype, mode="r", shape=self.shape))
        return self._map

    def __getitem__(self, index) -> np.ndarray:
        return np.asarray(self._array()[index])

    def __getstate__(self) -> dict:
        return {"path": self.path, "shape": self.shape, "dtype": self.dtype, "_map": None}


@contextmanager
def _locked(path: Path) -> Iterator[None]:
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: one builder at a time is the user's to ensure
        yield
        return
    with open(path, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


@dataclass(frozen=True)
class CacheSummary:
    folder: Path
    kind: str
    input_hw: tuple[int, int]
    recordings: int
    unreadable: int
    bytes: int


def existing_caches(data_root: Path) -> list[CacheSummary]:
    """Every cache folder under the dataset's cache root (for `data cache`)."""
    out = []
    base = cache_root(data_root)
    for folder in sorted(base.glob("*")) if base.is_dir() else []:
        try:
            doc = json.loads((folder / INDEX_FILE).read_text())
            entries = doc["entries"].values()
            out.append(CacheSummary(folder, str(doc["kind"]), tuple(doc["input_hw"]), len(entries),
                                    sum(bool(e[7]) for e in entries),
                                    sum(p.stat().st_size for p in folder.glob("*") if p.is_file())))
        except (OSError, ValueError, KeyError, TypeError, IndexError):
            continue
    return out

"""Datasets from the store: catalog rows + recordings → network inputs and per-property targets.

Two sources give the same inputs (a test holds them equal): the decoded cache (`learn/cache.py`, the
default: an epoch reads only a memory map, a whole batch at a time) and the recordings themselves
(`--no-cache`: each DataLoader worker keeps a few open recordings and their resized background; a
format-2 image is read at the file offset the probe pass found, with no HDF5 open). Either way the
max-contact frame of a recording is the one its stored contact measure names, computed only for
recordings that lack it, and unreadable recordings are found before the first epoch (`prepare_samples`),
never inside a loader worker.

Augmentation (the paper's random intensity offset; for video a jitter of the 9 time stamps) is drawn
per epoch from (seed, epoch) for every item at once, so it does not depend on the loader's workers.
"""

from __future__ import annotations

import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from clothcli.errors import ClothError, RecordingError
from clothcli.learn.cache import CacheSpec, Entry, FrameCache, stamp_or_none
from clothcli.learn.models import DEPTH_HEAD, GRIP_HEAD
from clothcli.learn.options import LEGACY_MARKERS
from clothcli.learn.preprocess import INTENSITY_OFFSET_MAX, TACTILE_SCALE, depth_input, tactile_frame
from clothcli.perception.frames import DEFAULT_STEP_FRAMES, sequence_indices
from clothcli.schema import Schema
from clothcli.store.catalog import LEARNING_KINDS, Catalog
from clothcli.store.recording import ImageChunks, RawChunks, open_iteration

MISSING = -1  # target of a property the garment has no label for: masked out of the loss
_OPEN_FILES_PER_WORKER = 128  # a file stays open across epochs (one descriptor each, no chunk cache used)
_AUGMENT_STREAM = 0xA06


@dataclass(frozen=True)
class Sample:
    path: str  # relative to the dataset root
    garment_id: int
    success: bool  # effective_valid: the reviewer's verdict, else the automatic contact verdict
    targets: tuple[int, ...]  # one class index per head, MISSING where unlabelled


def head_sizes(network: str, schema: Schema, grip_head: bool = False) -> dict[str, int]:
    """One head per property; `grip_head` (tactile networks): also GRIP_HEAD, poor (0) or good (1) data."""
    if network == "depth":
        return {DEPTH_HEAD: 2}
    heads = {p.key: p.n_classes for p in schema.properties}
    return {**heads, GRIP_HEAD: 2} if grip_head else heads


def collect_samples(catalog: Catalog, schema: Schema, network: str,
                    kinds: tuple[str, ...] = LEARNING_KINDS, grip_head: bool = False) -> list[Sample]:
    """Tactile networks: effectively valid iterations with frames. Depth: every iteration, success as target.
    Only iterations of sessions of `kinds` (default: collect and import, not explore; see options.learning_kinds).
    `grip_head` (tactile networks): a last target for GRIP_HEAD, 1 on valid iterations, 0 on the poor grips
    (contact, yet a review marked them invalid), which join with every property target MISSING.

    Ordered by path, not by catalog row: a dataset collected by parallel processes (rows in whichever
    order they committed) gives the same samples in the same order, hence the same training run."""
    labels_of: dict[int, dict[str, int]] = {}
    out: list[Sample] = []
    for row in sorted(catalog.iterations(kinds=kinds), key=lambda r: r.path):
        ok = row.effective_valid
        if network == "depth":
            targets: tuple[int, ...] = (int(ok),)
        else:
            if row.n_frames <= 0 or (not ok and not (grip_head and _poor_grip(row))):
                continue
            if ok:
                if row.garment_id not in labels_of:
                    labels_of[row.garment_id] = catalog.labels(row.garment_id, schema)
                labels = labels_of[row.garment_id]
                targets = tuple(int(labels.get(p.key, MISSING)) for p in schema.properties)
            else:
                targets = (MISSING,) * len(schema.properties)
            if grip_head:
                targets = (*targets, int(ok))
        out.append(Sample(row.path, row.garment_id, ok, targets))
    return out


def _poor_grip(row) -> bool:
    """Contact by the automatic verdict, yet a review says invalid: the touch happened and gave poor data."""
    return bool(row.contact) and row.review_verdict == "invalid"


def garment_strata(catalog: Catalog, schema: Schema) -> dict[int, str]:
    """Garment id → textile type key (the stratum of the test-garment draw), 'unknown' when unlabelled."""
    prop = schema.get("textile_type") if "textile_type" in schema.keys() else None
    strata: dict[int, str] = {}
    for g in catalog.garments():
        gid = int(g["garment_id"])
        labels = catalog.labels(gid, schema)
        strata[gid] = prop.classes[labels[prop.key]].key if prop and prop.key in labels else "unknown"
    return strata


# ---- finding what each sample needs, and which recordings cannot be read --------------------------------

@dataclass
class Prepared:
    """The samples that can be read, their cache (arrays or index only), and what was skipped."""

    samples: list[Sample]
    cache: FrameCache
    unreadable: list[tuple[str, str]]  # (path, why)
    scanned: int  # recordings whose contact measure had to be computed now
    added: int  # recordings newly added to the cache


def prepare_samples(root: Path, network: str, samples: list[Sample], input_hw: tuple[int, int], use_cache: bool,
                    workers: int = 0, progress=None, strict: bool = False, markers: str = LEGACY_MARKERS
                    ) -> Prepared:
    """Build (or reuse) the cache for `samples` and drop the unreadable ones (`strict`: refuse instead).
    `markers`: the model's ("remove" the printed dots from the tactile frames, or "keep" them)."""
    spec = CacheSpec.for_network(network, input_hw, arrays=use_cache, markers=markers)
    cache = FrameCache.for_dataset(root, spec)
    report = cache.build(root, [s.path for s in samples], workers, progress)
    bad = dict(report.unreadable)
    if bad and strict:
        listed = "; ".join(f"{p}: {why}" for p, why in report.unreadable[:5])
        more = f" (and {len(bad) - 5} more)" if len(bad) > 5 else ""
        raise ClothError(f"{len(bad)} unreadable recording(s) (--strict): {listed}{more}")
    return Prepared([s for s in samples if s.path not in bad], cache, report.unreadable, report.scanned,
                    report.added)


def worker_init(_worker_id: int) -> None:
    """One OpenCV thread per worker: the workers already use the cores."""
    cv2.setNumThreads(1)
    torch.set_num_threads(1)


def _passthrough(batch):
    return batch


class Loader(DataLoader):
    """A DataLoader whose workers fork safely beside OpenCV, and whose worker errors about a recording reach
    the user as the one line they are (torch re-raises them with the worker's whole traceback in the message).

    OpenCV's idle pool threads wait on a condition variable; a forked worker that sets its own thread count
    (`worker_init`) destroys its copy of that variable and waits forever for waiters that did not fork
    with it (seen as a hung training after the parent had used OpenCV). The pool is stopped while the
    workers fork and restarted after."""

    def __iter__(self):
        if self.num_workers > 0:
            before = cv2.getNumThreads()
            cv2.setNumThreads(1)  # joins the pool's threads
            try:
                batches = super().__iter__()
            finally:
                cv2.setNumThreads(before)
        else:
            batches = super().__iter__()
        while True:
            try:
                batch = next(batches)
            except StopIteration:
                return
            except RecordingError as exc:
                last = str(exc).strip().splitlines()[-1]
                raise RecordingError(last.split("RecordingError: ", 1)[-1]) from None
            yield batch


def make_loader(dataset: Dataset, batch: int, workers: int, shuffle: bool = False, generator=None, sampler=None,
                drop_last: bool = False, pin_memory: bool = False) -> DataLoader:
    """A DataLoader; a dataset that reads whole batches (`__getitems__`) hands its batch through as is.

    It always has a generator of its own: a loader without one draws its workers' base seed from torch's
    global generator, so whether a loader was made (e.g. a cache build on the first run only) would
    change the model's initialisation and dropout after it."""
    batched = hasattr(dataset, "__getitems__")
    return Loader(dataset, batch_size=batch, shuffle=shuffle and sampler is None, sampler=sampler,
                      generator=generator if generator is not None else torch.Generator().manual_seed(0),
                      num_workers=workers, worker_init_fn=worker_init, drop_last=drop_last,
                      pin_memory=pin_memory, collate_fn=_passthrough if batched else None)


# ---- the datasets --------------------------------------------------------------------------------------

class _Augmented(Dataset):
    """Targets and the per-epoch augmentation tables shared by every dataset here."""

    def __init__(self, samples: list[Sample], train: bool, seed: int):
        self.samples, self.train, self.seed = samples, train, seed
        heads = len(samples[0].targets) if samples else 0  # an empty set (no validation split on a tiny store)
        self.targets = torch.tensor([s.targets for s in samples], dtype=torch.long).reshape(len(samples), heads)
        self.set_epoch(0)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch
        rng = np.random.default_rng((self.seed, epoch, _AUGMENT_STREAM))
        n = len(self.samples)
        self.offsets = rng.uniform(-INTENSITY_OFFSET_MAX, INTENSITY_OFFSET_MAX, (n, 3)).astype(np.float32)
        self.shifts = rng.integers(-1, 1, n)  # the video's end: never past the max-contact frame (force only rises)
        self.steps = np.maximum(1, DEFAULT_STEP_FRAMES + rng.integers(-1, 2, n))
        self.flips = rng.random(n) < 0.5  # depth: a parallel gripper grips the same either way round

    def __len__(self) -> int:
        return len(self.samples)


class _Tactile(_Augmented):
    """`mode='image'`: the max-contact frame → (3, h, w). `mode='video'`: 9 frames at equal steps up to
    it → (9, 3, h, w). Training adds the random intensity offset, and for video the time-stamp jitter."""

    def __init__(self, samples: list[Sample], cache: FrameCache, mode: str, input_hw: tuple[int, int],
                 train: bool, seed: int):
        super().__init__(samples, train, seed)
        self.mode, self.input_hw = mode, tuple(input_hw)
        entries = [cache.entries[s.path] for s in samples]
        self.n_frames = np.array([e.n_frames for e in entries], np.int64)
        self.max_contact = np.array([e.max_contact for e in entries], np.int64)

    def frame_indices(self, i: int) -> np.ndarray:
        m, n = int(self.max_contact[i]), int(self.n_frames[i])
        if self.mode != "video":
            return np.array([m])
        if self.train:
            return sequence_indices(m, n, step_frames=int(self.steps[i]), end_shift=int(self.shifts[i]))
        return sequence_indices(m, n)

    def compose(self, frames: np.ndarray, backgrounds: np.ndarray, order: np.ndarray) -> np.ndarray:
        """Resized channel-first uint8 frames (B, T, 3, h, w) and backgrounds (B, 3, h, w) of items `order`
        → the network input (B, T, 3, h, w), or (B, 3, h, w) for the image network (three passes)."""
        x = frames.astype(np.float32)  # then in place: measured 1.5x faster than np.subtract(..., dtype=)
        x -= backgrounds[:, None]
        x *= 1.0 / TACTILE_SCALE  # a power of two: the same as tactile_input's division
        if self.train:
            x += self.offsets[order][:, None, :, None, None]
        return x if self.mode == "video" else x[:, 0]


class TactileDataset(_Tactile):
    """Straight from the recordings (`--no-cache`)."""

    def __init__(self, root: Path, samples: list[Sample], cache: FrameCache, mode: str,
                 input_hw: tuple[int, int], train: bool = False, seed: int = 0):
        super().__init__(samples, cache, mode, input_hw, train, seed)
        self.markers = cache.spec.markers
        self.files = _FileCache(root, input_hw, {s.path: cache.entries[s.path] for s in samples}, self.markers)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        sample = self.samples[i]
        try:
            raw, background = self.files.get(sample.path)
            scratch = self.files.scratch(raw)
            resized = np.stack([tactile_frame(raw.frame(int(k), scratch), self.input_hw, self.markers)
                                for k in self.frame_indices(i)]).transpose(0, 3, 1, 2)  # each before the next read
        except (KeyError, OSError, ValueError) as exc:
            raise RecordingError(f"{sample.path}: damaged recording ({exc})") from None
        x = self.compose(resized[None], background.transpose(2, 0, 1)[None], np.array([i]))[0]
        return torch.from_numpy(np.ascontiguousarray(x)), self.targets[i]


class CachedTactileDataset(_Tactile):
    """From the decoded cache; `__getitems__` reads a whole batch with one gather."""

    def __init__(self, samples: list[Sample], cache: FrameCache, mode: str, input_hw: tuple[int, int],
                 train: bool = False, seed: int = 0):
        super().__init__(samples, cache, mode, input_hw, train, seed)
        entries = [cache.entries[s.path] for s in samples]
        self.first_row = np.array([e.row for e in entries], np.int64)
        self.start = np.array([e.start for e in entries], np.int64)
        self.background_row = np.array([e.row + e.count - 1 for e in entries], np.int64)
        self.rows = cache.rows_map()

    def _batch(self, idx: list[int]) -> np.ndarray:
        order = np.asarray(idx, np.int64)
        frame_rows = np.stack([self.first_row[i] + self.frame_indices(i) - self.start[i] for i in idx])
        frames = self.rows[frame_rows.ravel()].reshape(*frame_rows.shape, *self.rows.shape[1:])
        return self.compose(frames, self.rows[self.background_row[order]], order)

    def __getitems__(self, idx: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
        return torch.from_numpy(self._batch(idx)), self.targets[np.asarray(idx, np.int64)]

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        return torch.from_numpy(self._batch([i])[0]), self.targets[i]


class DepthDataset(_Augmented):
    """The depth patch around the grip point → (1, s, s); target = the iteration's success flag.
    Training rotates the patch by 180° at random: a parallel gripper grips the same either way round.
    `cache` with arrays: read from the decoded cache; without: from the recordings."""

    def __init__(self, root: Path, samples: list[Sample], side_px: int, train: bool = False, seed: int = 0,
                 cache: FrameCache | None = None):
        super().__init__(samples, train, seed)
        self.root, self.side_px = Path(root), side_px
        self.files = _FileCache(root, None)
        self.rows = None
        if cache is not None and cache.spec.arrays:
            self.rows = cache.rows_map()
            self.row_of = np.array([cache.entries[s.path].row for s in samples], np.int64)

    def _input(self, i: int) -> np.ndarray:
        if self.rows is not None:
            return np.array(self.rows[self.row_of[i]])
        sample = self.samples[i]
        try:
            patch = self.files.get(sample.path)[0]["depth/patch_m"][()]
        except (KeyError, OSError) as exc:
            raise RecordingError(f"{sample.path}: damaged recording ({exc})") from None
        return depth_input(patch, self.side_px)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        x = self._input(i)
        if self.train and self.flips[i]:
            x = x[:, ::-1, ::-1]
        return torch.from_numpy(np.ascontiguousarray(x, np.float32)), self.targets[i]


class _FileCache:
    """A few open recordings per process, each with its background resized to the input (read once); reset
    when a forked worker inherits the parent's object. With `input_hw` (the tactile networks) a recording
    that is the file the probe pass before the first epoch read and checked (its size and modification time
    as in its index entry) is read without the checksum check: at the image offsets the entry holds
    (`ImageChunks`, no HDF5 open), else as `RawChunks`; a file changed since is read checked. Without
    `input_hw` (depth): the h5py file."""

    def __init__(self, root: Path, input_hw: tuple[int, int] | None, entries: dict[str, Entry] | None = None,
                 markers: str = LEGACY_MARKERS):
        self.root, self.input_hw, self.entries, self.markers = Path(root), input_hw, entries or {}, markers
        self._pid = -1
        self._files: OrderedDict[str, tuple] = OrderedDict()
        self._scratch = np.zeros(0, np.uint8)

    def scratch(self, raw: RawChunks | ImageChunks) -> np.ndarray:
        """One buffer per process that every raw chunk read goes through (see RawChunks.frame)."""
        if len(self._scratch) < raw.scratch_bytes:
            self._scratch = np.empty(raw.scratch_bytes, np.uint8)
        return self._scratch

    def get(self, rel_path: str) -> tuple:
        """(RawChunks of the open file and its resized background, or the h5py file and None)."""
        if self._pid != os.getpid():
            self._files = OrderedDict()
            self._pid = os.getpid()
        entry = self._files.pop(rel_path, None)
        if entry is None:
            entry = self._open(self.root / rel_path, self.entries.get(rel_path))
            while len(self._files) >= _OPEN_FILES_PER_WORKER:
                self._files.popitem(last=False)[1][0].close()
        self._files[rel_path] = entry
        return entry

    def _open(self, path: Path, probed: Entry | None) -> tuple:
        if self.input_hw is None:
            return open_iteration(path), None
        if probed is None or probed.stamp is None or stamp_or_none(path) != probed.stamp:
            raw = RawChunks.verified(open_iteration(path))
        elif probed.chunks:
            raw = ImageChunks(path, probed.image_shape, probed.chunks, probed.start)
        else:
            raw = RawChunks.open(path)
        try:
            return raw, tactile_frame(raw.background(self.scratch(raw)), self.input_hw, self.markers)
        except BaseException:
            raw.close()
            raise

    def __getstate__(self) -> dict:
        return {"root": self.root, "input_hw": self.input_hw, "entries": self.entries, "markers": self.markers,
                "_pid": -1, "_files": OrderedDict(), "_scratch": np.zeros(0, np.uint8)}


def make_dataset(network: str, root: Path, samples: list[Sample], cache: FrameCache, input_hw: tuple[int, int],
                 train: bool, seed: int) -> Dataset:
    """The dataset for `network` over `samples`: from the decoded cache when it holds arrays."""
    if network == "depth":
        return DepthDataset(root, samples, input_hw[0], train, seed, cache)
    mode = "video" if network == "video" else "image"
    if cache.spec.arrays:
        return CachedTactileDataset(samples, cache, mode, input_hw, train, seed)
    return TactileDataset(root, samples, cache, mode, input_hw, train, seed)

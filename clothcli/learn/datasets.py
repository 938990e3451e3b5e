"""Datasets from the store: catalog rows + HDF5 recordings → network inputs and per-property targets.

HDF5 files are opened lazily inside whichever process reads them (each DataLoader worker keeps its own
small cache of open files; nothing is opened in the parent before the workers fork). The max-contact
frame of each iteration is computed once (a scan over the videos with `judge_contact`) and cached in
`contact_index.json` next to the model; recordings are never rewritten.
"""

from __future__ import annotations

import json
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from clothcli.errors import RecordingError
from clothcli.learn.models import DEPTH_HEAD
from clothcli.learn.preprocess import add_intensity_offset, depth_input, tactile_input, tactile_sequence
from clothcli.perception.contact import judge_contact
from clothcli.perception.frames import jittered_sequence_indices, sequence_indices
from clothcli.schema import Schema
from clothcli.store import durable
from clothcli.store.catalog import LEARNING_KINDS, Catalog
from clothcli.store.recording import open_iteration

MISSING = -1  # target of a property the garment has no label for: masked out of the loss
CONTACT_INDEX_FILE = "contact_index.json"
_OPEN_FILES_PER_WORKER = 16


@dataclass(frozen=True)
class Sample:
    path: str  # relative to the dataset root
    garment_id: int
    success: bool  # effective_valid: the reviewer's verdict, else the automatic contact verdict
    targets: tuple[int, ...]  # one class index per head, MISSING where unlabelled


def head_sizes(network: str, schema: Schema) -> dict[str, int]:
    if network == "depth":
        return {DEPTH_HEAD: 2}
    return {p.key: p.n_classes for p in schema.properties}


def collect_samples(catalog: Catalog, schema: Schema, network: str,
                    kinds: tuple[str, ...] = LEARNING_KINDS) -> list[Sample]:
    """Tactile networks: effectively valid iterations with frames. Depth: every iteration, success as target.
    Only iterations of sessions of `kinds` (default: collect and import, not explore; see options.learning_kinds)."""
    labels_of: dict[int, dict[str, int]] = {}
    out: list[Sample] = []
    for row in catalog.iterations(kinds=kinds):
        ok = row.effective_valid
        if network == "depth":
            targets: tuple[int, ...] = (int(ok),)
        else:
            if not ok or row.n_frames <= 0:
                continue
            if row.garment_id not in labels_of:
                labels_of[row.garment_id] = catalog.labels(row.garment_id, schema)
            labels = labels_of[row.garment_id]
            targets = tuple(int(labels.get(p.key, MISSING)) for p in schema.properties)
        out.append(Sample(row.path, row.garment_id, ok, targets))
    return out


def garment_strata(catalog: Catalog, schema: Schema) -> dict[int, str]:
    """Garment id → textile type key (the stratum of the test-garment draw), 'unknown' when unlabelled."""
    prop = schema.get("textile_type") if "textile_type" in schema.keys() else None
    strata: dict[int, str] = {}
    for g in catalog.garments():
        gid = int(g["garment_id"])
        labels = catalog.labels(gid, schema)
        strata[gid] = prop.classes[labels[prop.key]].key if prop and prop.key in labels else "unknown"
    return strata


class _FileCache:
    """A few open HDF5 files per process (with their background frame, read once); reset when a forked
    worker inherits the parent's object."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self._pid = -1
        self._files: OrderedDict[str, list] = OrderedDict()

    def _entry(self, rel_path: str) -> list:
        if self._pid != os.getpid():
            self._files = OrderedDict()
            self._pid = os.getpid()
        entry = self._files.pop(rel_path, None)
        if entry is None:
            entry = [open_iteration(self.root / rel_path), None]
            while len(self._files) >= _OPEN_FILES_PER_WORKER:
                self._files.popitem(last=False)[1][0].close()
        self._files[rel_path] = entry
        return entry

    def get(self, rel_path: str):
        return self._entry(rel_path)[0]

    def background(self, rel_path: str) -> np.ndarray:
        entry = self._entry(rel_path)
        if entry[1] is None:
            entry[1] = entry[0]["gelsight/background"][()]
        return entry[1]

    def __getstate__(self) -> dict:
        return {"root": self.root, "_pid": -1, "_files": OrderedDict()}


def read_frames(h5, indices: np.ndarray) -> np.ndarray:
    """Frames at `indices` (any order, repeats allowed), each chunk read once. One read per frame:
    h5py's fancy (list) indexing is ~50x slower than single-frame reads on one-frame chunks."""
    unique, inverse = np.unique(np.asarray(indices), return_inverse=True)
    frames = h5["gelsight/frames"]
    return np.stack([frames[int(i)] for i in unique])[inverse]


class _ContactScan(Dataset):
    def __init__(self, root: Path, paths: list[str]):
        self.files = _FileCache(root)
        self.paths = paths

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int) -> tuple[int, int, int]:
        h5 = self.files.get(self.paths[i])
        frames = h5["gelsight/frames"]
        verdict = judge_contact(frames[()], h5["gelsight/background"][()])
        return i, int(verdict.max_contact_index), int(frames.shape[0])


class ContactIndex:
    """Max-contact frame per iteration path, cached as JSON (finished recordings never change)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.entries: dict[str, list[int]] = {}
        if self.path.exists():
            try:
                self.entries = {k: [int(a), int(b)] for k, (a, b) in json.loads(self.path.read_text()).items()}
            except (ValueError, TypeError, OSError):
                self.entries = {}  # a damaged cache is recomputed, never trusted

    def ensure(self, root: Path, paths: list[str], workers: int = 0, progress=None) -> None:
        missing = sorted({p for p in paths if p not in self.entries})
        if not missing:
            return
        loader = DataLoader(_ContactScan(root, missing), batch_size=None, num_workers=workers,
                            worker_init_fn=worker_init)
        task = progress.add_task("max-contact frames", total=len(missing)) if progress else None
        for i, index, n in loader:
            self.entries[missing[int(i)]] = [int(index), int(n)]
            if progress:
                progress.advance(task)
        self.save()

    def save(self) -> None:
        durable.write_text(self.path, json.dumps(self.entries))

    def max_contact(self, path: str) -> tuple[int, int]:
        index, n = self.entries[path]
        return index, n


def worker_init(_worker_id: int) -> None:
    """One OpenCV thread per worker: the workers already use the cores."""
    cv2.setNumThreads(1)
    torch.set_num_threads(1)


class TactileDataset(Dataset):
    """`mode='image'`: the max-contact frame → (3, h, w). `mode='video'`: 9 frames at equal steps up to
    it → (9, 3, h, w). Training adds the paper's augmentation: a random intensity offset, and for video a
    slight jitter of the selected time stamps. Randomness is seeded by (seed, epoch, item)."""

    def __init__(self, root: Path, samples: list[Sample], contact: ContactIndex, mode: str,
                 input_hw: tuple[int, int], train: bool = False, seed: int = 0):
        self.files = _FileCache(root)
        self.samples = samples
        self.max_contact = [contact.max_contact(s.path) for s in samples]
        self.mode, self.input_hw, self.train, self.seed = mode, tuple(input_hw), train, seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        sample = self.samples[i]
        rng = np.random.default_rng((self.seed, self.epoch, i))
        try:
            h5 = self.files.get(sample.path)
            index, n = self.max_contact[i]
            background = self.files.background(sample.path)
            if self.mode == "video":
                idx = jittered_sequence_indices(index, n, rng) if self.train else sequence_indices(index, n)
                x = tactile_sequence(read_frames(h5, idx), background, self.input_hw)
            else:
                x = tactile_input(h5["gelsight/frames"][max(index, 0)], background, self.input_hw)
        except (KeyError, OSError) as exc:
            raise RecordingError(f"{sample.path}: damaged recording ({exc})") from None
        if self.train:
            x = add_intensity_offset(x, rng)
        return torch.from_numpy(x), torch.tensor(sample.targets, dtype=torch.long)


class DepthDataset(Dataset):
    """The depth patch around the grip point → (1, s, s); target = the iteration's success flag.
    Training rotates the patch by 180° at random: a parallel gripper grips the same either way round."""

    def __init__(self, root: Path, samples: list[Sample], side_px: int, train: bool = False, seed: int = 0):
        self.files = _FileCache(root)
        self.samples, self.side_px, self.train, self.seed = samples, side_px, train, seed
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor]:
        sample = self.samples[i]
        try:
            patch = self.files.get(sample.path)["depth/patch_m"][()]
        except (KeyError, OSError) as exc:
            raise RecordingError(f"{sample.path}: damaged recording ({exc})") from None
        x = depth_input(patch, self.side_px)
        if self.train and np.random.default_rng((self.seed, self.epoch, i)).random() < 0.5:
            x = np.ascontiguousarray(x[:, ::-1, ::-1])
        return torch.from_numpy(x), torch.tensor(sample.targets, dtype=torch.long)


def make_dataset(network: str, root: Path, samples: list[Sample], contact: ContactIndex | None,
                 input_hw: tuple[int, int], train: bool, seed: int) -> Dataset:
    if network == "depth":
        return DepthDataset(root, samples, input_hw[0], train, seed)
    assert contact is not None
    return TactileDataset(root, samples, contact, "video" if network == "video" else "image", input_hw, train, seed)

"""Where the dataset lies: an extracted folder or `Data_ICRA18.tar` itself, indexed without extracting it.

Both give the same `DatasetIndex`: the three metadata documents and, per (cloth, trial), where its files
are. A folder's trial is read in place. A tar is scanned once (member headers only: the archive is
uncompressed, so each member's data offset is known) and a trial's few files are later copied by offset
into a temporary folder, one trial at a time, so the archive is never extracted whole and worker
processes need no shared tarfile object. Compressed archives cannot be read by offset and are refused.
"""

from __future__ import annotations

import json
import shutil
import tarfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Any

from clothcli.errors import DatasetError

CLOTH_METADATA = "cloth_metadata.json"
SPLIT_METADATA: dict[str, tuple[str, ...]] = {
    "train": ("train_metadata.json", "train_data.json"),
    "test": ("test_metadata.json", "test_data.json"),
}
DATA_DIR = "Data"
VIDEO_NAME = "GelSight_video.mp4"
BACKGROUND_NAME = "background.png"
KINECT_PREFIX = "KinectFixed_"
_COPY_CHUNK = 1 << 20


@dataclass(frozen=True)
class TrialLocation:
    """A trial's files: a folder on disk, or (name, data offset, size) members of an uncompressed tar."""

    cloth: int
    trial: int
    folder: str | None = None
    tar_path: str | None = None
    members: tuple[tuple[str, int, int], ...] = ()


@dataclass
class DatasetIndex:
    origin: str  # the PATH given, for messages
    documents: dict[str, Any]  # file name → parsed JSON, for the metadata files present
    trials: dict[tuple[int, int], TrialLocation] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)  # damage found while indexing (reported, not fatal)


def _parse_json(name: str, raw: bytes) -> Any:
    try:
        return json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{name}: not valid JSON ({exc})") from None


def _metadata_names() -> tuple[str, ...]:
    return (CLOTH_METADATA, *(n for names in SPLIT_METADATA.values() for n in names))


def _trial_key(parts: tuple[str, ...]) -> tuple[int, int] | None:
    """('Data', '12', '3') → (12, 3); anything else None. Zero-padded folder names are the same trial."""
    if len(parts) == 3 and parts[0] == DATA_DIR and parts[1].isdigit() and parts[2].isdigit():
        return int(parts[1]), int(parts[2])
    return None


# ---- extracted folder ---------------------------------------------------------------------------------
def _find_root(path: Path) -> Path:
    """The folder holding cloth_metadata.json: PATH itself or a folder one or two levels below it."""
    for depth in range(3):
        found = sorted(path.glob("/".join(["*"] * depth + [CLOTH_METADATA])))
        if found:
            return found[0].parent
    raise DatasetError(f"{path}: no {CLOTH_METADATA} here or in its subfolders; is this the ICRA18 dataset?")


def index_folder(path: Path) -> DatasetIndex:
    root = _find_root(path)
    docs = {name: _parse_json(name, (root / name).read_bytes()) for name in _metadata_names()
            if (root / name).is_file()}
    index = DatasetIndex(str(path), docs)
    data = root / DATA_DIR
    if data.is_dir():
        for cloth_dir in data.iterdir():
            if not (cloth_dir.is_dir() and cloth_dir.name.isdigit()):
                continue
            for trial_dir in cloth_dir.iterdir():
                key = _trial_key((DATA_DIR, cloth_dir.name, trial_dir.name))
                if key is not None and trial_dir.is_dir():
                    index.trials[key] = TrialLocation(key[0], key[1], folder=str(trial_dir))
    return index


# ---- the tar itself -----------------------------------------------------------------------------------
def _read_span(tar_path: str, offset: int, size: int) -> bytes:
    with open(tar_path, "rb") as fh:
        fh.seek(offset)
        return fh.read(size)


def index_tar(path: Path) -> DatasetIndex:
    files: dict[PurePosixPath, tuple[int, int]] = {}
    notes: list[str] = []
    try:
        with tarfile.open(path, "r:") as tar:  # "r:" = uncompressed only: offsets must be real
            try:
                for member in tar:
                    if member.isreg() and not member.issparse():
                        files[PurePosixPath(member.name)] = (member.offset_data, member.size)
            except tarfile.ReadError as exc:  # a truncated download: keep what came before the cut
                notes.append(f"archive is damaged or truncated after {len(files)} files ({exc})")
    except tarfile.ReadError as exc:
        raise DatasetError(
            f"{path}: not an uncompressed tar archive ({exc}); extract it and import the folder instead"
        ) from None
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read ({exc.strerror or exc})") from None
    roots = sorted((p.parent for p in files if p.name == CLOTH_METADATA), key=lambda p: len(p.parts))
    if not roots:
        why = f"is damaged or truncated after {len(files)} files, before" if notes else "holds no"
        raise DatasetError(f"{path}: the archive {why} {CLOTH_METADATA}; is this the whole ICRA18 dataset?")
    root = roots[0]
    docs = {}
    for name in _metadata_names():
        if root / name in files:
            docs[name] = _parse_json(name, _read_span(str(path), *files[root / name]))
    index = DatasetIndex(str(path), docs, notes=notes)
    grouped: dict[tuple[int, int], list[tuple[str, int, int]]] = {}
    for member_path, (offset, size) in files.items():
        try:
            rel = member_path.relative_to(root)
        except ValueError:
            continue
        key = _trial_key(rel.parts[:-1])
        if key is not None:
            grouped.setdefault(key, []).append((rel.name, offset, size))
    for key, members in grouped.items():
        index.trials[key] = TrialLocation(key[0], key[1], tar_path=str(path), members=tuple(sorted(members)))
    return index


def index_dataset(path: str | Path) -> DatasetIndex:
    p = Path(path)
    if p.is_dir():
        return index_folder(p)
    if p.is_file():
        return index_tar(p)
    raise DatasetError(f"{p}: no such folder or file")


def materialize(location: TrialLocation, scratch: Path) -> Path:
    """A local folder with the trial's files: the folder itself, or its tar members copied into `scratch`."""
    if location.folder is not None:
        return Path(location.folder)
    assert location.tar_path is not None
    scratch.mkdir(parents=True, exist_ok=True)
    with open(location.tar_path, "rb") as src:
        for name, offset, size in location.members:
            src.seek(offset)
            with open(scratch / name, "wb") as dst:
                left = size
                while left > 0:
                    chunk = src.read(min(_COPY_CHUNK, left))
                    if not chunk:
                        raise DatasetError(f"{location.tar_path}: archive ends inside {name} (truncated download?)")
                    dst.write(chunk)
                    left -= len(chunk)
    return scratch


def clear_scratch(scratch: Path) -> None:
    shutil.rmtree(scratch, ignore_errors=True)

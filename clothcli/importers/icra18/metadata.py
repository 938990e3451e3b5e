"""The dataset's three JSON documents → cloth label lists and trial entries, with every oddity reported.

Accepted shapes (copies of the dataset differ): `cloth_metadata.json` is a mapping {cloth index: [11
ints]} or a list whose position is the cloth index; the split files are a list of entries
{cloth_index, trial_index, status} (or a mapping holding one such list), named `*_metadata.json` or
`*_data.json`. A bad entry is a `Problem` (reported, skipped), never fatal; a missing cloth file or no
split file at all is a DatasetError: there is nothing to import.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from clothcli.errors import DatasetError
from clothcli.importers.icra18.source import CLOTH_METADATA, SPLIT_METADATA

STATUS_SUCCESS = 1
STATUS_SLIPPED = -1


@dataclass(frozen=True)
class TrialEntry:
    cloth: int
    trial: int
    status: int  # 1 success, -1 slipped after the grasp
    split: str  # "train" | "test"


@dataclass(frozen=True)
class Problem:
    where: str  # "cloth 12 trial 3", "train_data.json[7]", ...
    reason: str


@dataclass
class Metadata:
    cloth_labels: dict[int, Any]  # cloth index → its raw label list
    entries: list[TrialEntry]
    problems: list[Problem]
    split_files: dict[str, str]  # split → the file name it came from


def _as_index(value: Any) -> int | None:
    if isinstance(value, bool):
        return None
    if isinstance(value, int):
        return value if value >= 0 else None
    if isinstance(value, str) and value.strip().isdigit():
        return int(value.strip())
    if isinstance(value, float) and value.is_integer() and value >= 0:
        return int(value)
    return None


def _cloth_labels(doc: Any) -> dict[int, Any]:
    if isinstance(doc, list):
        return dict(enumerate(doc))
    if isinstance(doc, dict):
        out = {}
        for key, value in doc.items():
            index = _as_index(key)
            if index is None:
                raise DatasetError(f"{CLOTH_METADATA}: key {key!r} is not a cloth index")
            out[index] = value
        return out
    raise DatasetError(f"{CLOTH_METADATA}: expected a mapping of cloth index to 11 labels")


def _entry_list(name: str, doc: Any) -> list[Any]:
    if isinstance(doc, list):
        return doc
    if isinstance(doc, dict):
        lists = [v for v in doc.values() if isinstance(v, list)]
        if len(lists) == 1:
            return lists[0]
    raise DatasetError(f"{name}: expected a list of {{cloth_index, trial_index, status}} entries")


def parse_metadata(documents: dict[str, Any]) -> Metadata:
    if CLOTH_METADATA not in documents:
        raise DatasetError(f"{CLOTH_METADATA} is missing; is this the ICRA18 dataset?")
    labels = _cloth_labels(documents[CLOTH_METADATA])
    problems: list[Problem] = []
    entries: list[TrialEntry] = []
    split_files: dict[str, str] = {}
    seen: dict[tuple[int, int], str] = {}
    cloth_split: dict[int, str] = {}
    for split, names in SPLIT_METADATA.items():
        name = next((n for n in names if n in documents), None)
        if name is None:
            continue
        split_files[split] = name
        for i, raw in enumerate(_entry_list(name, documents[name])):
            where = f"{name}[{i}]"
            if not isinstance(raw, dict):
                problems.append(Problem(where, "entry is not a mapping"))
                continue
            cloth, trial = _as_index(raw.get("cloth_index")), _as_index(raw.get("trial_index"))
            status = raw.get("status")
            if cloth is None or trial is None:
                problems.append(Problem(where, "cloth_index / trial_index missing or not a non-negative integer"))
                continue
            if status not in (STATUS_SUCCESS, STATUS_SLIPPED) or isinstance(status, bool):
                problems.append(Problem(f"cloth {cloth} trial {trial}", f"status {status!r} is neither 1 nor -1"))
                continue
            if (cloth, trial) in seen:
                problems.append(Problem(f"cloth {cloth} trial {trial}", f"listed again in {where}; first kept"))
                continue
            if cloth_split.setdefault(cloth, split) != split:
                problems.append(Problem(f"cloth {cloth} trial {trial}",
                                        f"cloth is in both splits; kept in {cloth_split[cloth]}"))
            seen[(cloth, trial)] = where
            entries.append(TrialEntry(cloth, trial, int(status), cloth_split[cloth]))
    if not split_files:
        wanted = " / ".join(n for names in SPLIT_METADATA.values() for n in names)
        raise DatasetError(f"no split file found (one of {wanted}); is this the ICRA18 dataset?")
    return Metadata(labels, entries, problems, split_files)

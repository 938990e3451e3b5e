"""The paper's split (Sec. IV-C): unseen test garments, and within the training pool 85 % / 15 % of the
iterations for training / validation (seen garments).

Garments, not iterations, are held out for the test set, so "unseen" means a garment the network never
touched. The test garments are drawn per textile type (stratified, seeded) so that they cover the types,
as the paper's hand-made division did. The split is saved with the model (iteration files by their path
relative to the dataset root: paths are stable, catalog row ids are not) and can be fixed from a file.

Models know where their split came from: a model stores its split and a hash of its test-garment set
(`garment_set_hash`), and `split_conflicts` says where two models' splits disagree on which garments are
unseen: a model started from another (`train --pretrained`) or paired with another (`explore --evaluate`)
must never have trained on the garments the other is tested on.
"""

from __future__ import annotations

import hashlib
import json
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from clothcli.errors import ClothError
from clothcli.store import durable

PAPER_TEST_FRACTION = 30 / 153
PAPER_VAL_FRACTION = 0.15
from clothcli.learn.options import SPLIT_MODES  # noqa: E402,F401  (the CLI shows them without numpy)


@dataclass
class Split:
    """Which garments are unseen, and which iterations of the others are validation."""

    method: str  # 'random', 'icra18' or 'file'
    seed: int
    pool_garments: list[int]
    test_garments: list[int]
    val_paths: list[str]  # iterations of pool garments held out for validation (seen garments)
    train_paths: list[str] = field(default_factory=list)

    def role(self, garment_id: int, path: str) -> str | None:
        """'train', 'val', 'test', or None for a garment the split does not know (collected later)."""
        if garment_id in self._test:
            return "test"
        if garment_id in self._pool:
            return "val" if path in self._val else "train"
        return None

    def __post_init__(self) -> None:
        self._test = set(self.test_garments)
        self._pool = set(self.pool_garments)
        self._val = set(self.val_paths)

    @property
    def test_hash(self) -> str:
        return garment_set_hash(self.test_garments)

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if not k.startswith("_")}

    @classmethod
    def from_dict(cls, doc: dict) -> Split:
        try:
            return cls(method=str(doc["method"]), seed=int(doc["seed"]),
                       pool_garments=[int(g) for g in doc["pool_garments"]],
                       test_garments=[int(g) for g in doc["test_garments"]],
                       val_paths=[str(p) for p in doc["val_paths"]],
                       train_paths=[str(p) for p in doc.get("train_paths", [])])
        except (KeyError, TypeError, ValueError) as exc:
            raise ClothError(f"split: missing or malformed field ({exc})") from None

    def save(self, path: Path) -> None:
        durable.write_text(path, json.dumps(self.to_dict(), indent=1))


def garment_set_hash(garments: Iterable[int]) -> str:
    """A short, order-free fingerprint of a set of garment ids (sha256 of the sorted ids)."""
    text = ",".join(str(g) for g in sorted({int(g) for g in garments}))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def split_conflicts(trained: Split, tested: Split) -> list[int]:
    """Garments the `trained` split trained on (its pool) that the `tested` split holds out as unseen."""
    return sorted(set(trained.pool_garments) & set(tested.test_garments))


def check_split_garments(split: Split, known_garments: Iterable[int], source: str) -> None:
    """Every garment a split file names must be in the catalog (a typo would silently shrink a set)."""
    missing = sorted((set(split.pool_garments) | set(split.test_garments)) - {int(g) for g in known_garments})
    if missing:
        raise ClothError(f"{source}: garments {garment_list(missing)} are not in the catalog")


def garment_list(garments: list[int], n: int = 12) -> str:
    shown = ", ".join(str(g) for g in garments[:n])
    return shown + (f" and {len(garments) - n} more" if len(garments) > n else "")


def load_split_file(path: str | Path) -> Split:
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise ClothError(f"{p}: no such split file") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise ClothError(f"{p}: not a split file (JSON: {exc})") from None
    split = Split.from_dict(doc)
    overlap = set(split.pool_garments) & set(split.test_garments)
    if overlap:
        raise ClothError(f"{p}: garments {sorted(overlap)[:5]} are both in the pool and in the test set")
    split.method = "file"
    return split


def choose_test_garments(strata: dict[int, str], test_fraction: float, rng: np.random.Generator) -> list[int]:
    """Garment id → stratum (textile type) in; about `test_fraction` of the garments out, every stratum
    with at least two garments giving at least one (so the test set covers the types), the rest
    apportioned by largest remainder."""
    groups: dict[str, list[int]] = defaultdict(list)
    for gid in sorted(strata):
        groups[strata[gid]].append(gid)
    n_total = len(strata)
    target = int(round(n_total * test_fraction))
    if n_total >= 2:
        target = min(max(target, 1), n_total - 1)
    names = sorted(groups)
    quota = {g: (len(groups[g]) * test_fraction) for g in names}
    take = {g: (max(1, int(quota[g])) if len(groups[g]) >= 2 else int(quota[g])) for g in names}
    order = sorted(names, key=lambda g: (quota[g] - int(quota[g]), rng.random()), reverse=True)
    while sum(take.values()) < target:
        grew = False
        for g in order:
            if sum(take.values()) >= target:
                break
            if take[g] < len(groups[g]) - 1 or (len(groups[g]) == 1 and take[g] == 0):
                take[g] += 1
                grew = True
        if not grew:
            break
    while sum(take.values()) > target:  # too many small strata: drop from the largest takes first
        g = max(names, key=lambda s: (take[s], rng.random()))
        take[g] -= 1
    chosen: list[int] = []
    for g in names:
        members = list(groups[g])
        rng.shuffle(members)
        chosen += members[:take[g]]
    return sorted(chosen)


def split_iterations(items: list[tuple[str, bool]], val_fraction: float, rng: np.random.Generator) -> list[str]:
    """(path, success flag) of the pool's iterations → the validation paths: `val_fraction` of the
    successful and of the failed ones separately, so both the tactile and the depth networks see 85/15."""
    val: list[str] = []
    for flag in (True, False):
        paths = sorted(p for p, ok in items if ok == flag)
        rng.shuffle(paths)
        val += paths[:int(round(len(paths) * val_fraction))]
    return sorted(val)


def make_split(garment_strata: dict[int, str], iterations: list[tuple[int, str, bool]], seed: int,
               method: str = "random", garment_splits: dict[int, str | None] | None = None,
               test_fraction: float = PAPER_TEST_FRACTION, val_fraction: float = PAPER_VAL_FRACTION) -> Split:
    """`iterations`: (garment id, path, success flag). `method='icra18'` takes the test garments from the
    catalog's `split` column (`garment_splits`), as the imported ICRA18 dataset defines them."""
    rng = np.random.default_rng(seed)
    garments = sorted({g for g, _, _ in iterations})  # a garment without iterations would waste a test slot
    if method == "icra18":
        splits = garment_splits or {}
        unknown = [g for g in garments if splits.get(g) not in ("train", "test")]
        if unknown:
            raise ClothError(f"--split icra18: garments {unknown[:5]} have no train/test split in the catalog "
                             f"({len(unknown)} in all); import the ICRA18 dataset or use --split random")
        test = sorted(g for g in garments if splits[g] == "test")
    elif method == "random":
        test = choose_test_garments({g: garment_strata.get(g, "unknown") for g in garments}, test_fraction, rng)
    else:
        raise ClothError(f"unknown split {method!r}; choose one of {', '.join(SPLIT_MODES)}")
    test_set = set(test)
    pool = [g for g in garments if g not in test_set]
    val = split_iterations([(p, ok) for g, p, ok in iterations if g not in test_set], val_fraction, rng)
    val_set = set(val)
    train = sorted(p for g, p, _ in iterations if g not in test_set and p not in val_set)
    return Split(method, int(seed), pool, test, val, train)

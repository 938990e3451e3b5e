"""Model files: weights plus everything needed to trust them (config, schema hash, split, metrics).

Written atomically (temporary name, fsync, rename) so an interrupted training leaves the previous
checkpoint intact. Read with `torch.load(weights_only=True)`: a model file from elsewhere cannot run code.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import torch

from clothcli.errors import ModelError
from clothcli.learn.splits import Split, garment_list, split_conflicts
from clothcli.schema import Schema
from clothcli.store import durable

FORMAT_NAME = "clothcli-model"
FORMAT_VERSION = 1
CHECKPOINT_FILE = "model.pt"
TEST_HASH_KEY = "test_garments_hash"  # the hash of the model's test-garment set (learn/splits.py)


def save_checkpoint(path: Path, payload: dict[str, Any]) -> Path:
    doc = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, **payload}
    return durable.atomic_write(path, lambda tmp: torch.save(doc, tmp))


def split_provenance(split: Split) -> dict[str, Any]:
    """The checkpoint keys that say where a model's split came from (beside the split itself)."""
    return {TEST_HASH_KEY: split.test_hash}


def model_split(path: str | Path) -> Split | None:
    """The split a clothcli model file was trained on; None for plain weights (an ImageNet state dict).

    Read memory-mapped: only the small metadata is loaded, not the weights.
    """
    try:
        doc = torch.load(path, map_location="cpu", weights_only=True, mmap=True)
    except Exception:  # noqa: BLE001 - not a zip checkpoint: whoever loads its weights reports why
        return None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME or "split" not in doc:
        return None
    split = Split.from_dict(doc["split"])
    stored = doc.get(TEST_HASH_KEY)
    if stored is not None and stored != split.test_hash:
        raise ModelError(f"{path}: its test-garment hash {stored} does not match its split's ({split.test_hash}); "
                         "the file was altered")
    return split


def check_pretrained_split(path: str | Path, split: Split) -> None:
    """`train --pretrained M`: M's split and the new one must agree on which garments are unseen."""
    start = model_split(path)
    if start is None:
        return
    tested_here = split_conflicts(split, start)  # M's test garments in the new training pool
    seen_there = split_conflicts(start, split)  # garments M trained on that the new model is tested on
    problems = []
    if tested_here:
        problems.append(f"its test garments {garment_list(tested_here)} are in this training pool")
    if seen_there:
        problems.append(f"it trained on garments {garment_list(seen_there)} that this split holds out as unseen")
    if problems:
        raise ModelError(f"--pretrained {path}: {'; '.join(problems)} (test set {start.test_hash} vs "
                         f"{split.test_hash}); train on its split: --split-file with its split.json")


def resolve_model_path(path: str | Path) -> Path:
    """A model file, or a training output folder holding `model.pt`."""
    p = Path(path)
    if p.is_dir():
        p = p / CHECKPOINT_FILE
    if not p.exists():
        raise ModelError(f"{path}: no such model (train one with `clothcli train tactile --out DIR`)")
    return p


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    p = resolve_model_path(path)
    try:
        doc = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - a truncated zip, a pickle, or another format altogether
        raise ModelError(f"{p}: not a clothcli model file ({type(exc).__name__})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT_NAME:
        raise ModelError(f"{p}: not a clothcli model file")
    if int(doc.get("format_version", -1)) != FORMAT_VERSION:
        raise ModelError(f"{p}: model format version {doc.get('format_version')} is not supported "
                         f"(this clothcli reads {FORMAT_VERSION})")
    return doc


def check_schema(doc: dict[str, Any], schema: Schema, path: str | Path = "model") -> None:
    """A model's class indices mean something only under the schema it was trained with."""
    if doc["network"] == "depth":
        return  # grip success does not depend on the property schema
    tag = doc.get("schema", {})
    if tag.get("schema_hash") != schema.content_hash:
        raise ModelError(f"{path}: model was trained under schema {tag.get('schema_hash')!r}, "
                         f"this clothcli's label schema is {schema.content_hash!r}; retrain or use that schema")


def model_from_checkpoint(doc: dict[str, Any]) -> torch.nn.Module:
    """The network a checkpoint describes, with its weights, in eval mode."""
    from clothcli.learn.models import build_model

    heads = {k: int(n) for k, n in zip(doc["head_keys"], doc["head_sizes"], strict=True)}
    model = build_model(doc["network"], doc["arch"], heads, float(doc["config"].get("dropout", 0.5)))
    try:
        model.load_state_dict(doc["model_state"])
    except RuntimeError as exc:
        raise ModelError(f"model weights do not fit the {doc['arch']} {doc['network']} network ({exc})") from None
    return model.eval()

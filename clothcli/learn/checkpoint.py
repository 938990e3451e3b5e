"""Model files: weights plus everything needed to trust them (config, schema hash, split, metrics).

Written atomically (temporary name, fsync, rename) so an interrupted training leaves the previous
checkpoint intact. Read with `torch.load(weights_only=True)`: a model file from elsewhere cannot run code.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import torch

from clothcli.errors import ModelError
from clothcli.schema import Schema
from clothcli.store.durable import fsync_path

FORMAT_NAME = "clothcli-model"
FORMAT_VERSION = 1
CHECKPOINT_FILE = "model.pt"


def save_checkpoint(path: Path, payload: dict[str, Any]) -> Path:
    final = Path(path)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.with_name(f".{final.name}.{os.getpid()}.partial")
    try:
        torch.save({"format": FORMAT_NAME, "format_version": FORMAT_VERSION, **payload}, tmp)
        fsync_path(tmp)
        os.replace(tmp, final)
        fsync_path(final.parent)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return final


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


def model_network(path: str | Path) -> str | None:
    """The network of a model file ('tactile', 'video', 'depth'), or None if it is not a clothcli model; the
    weights are memory-mapped, not read, so scanning a folder of large models stays cheap."""
    try:
        doc = torch.load(Path(path), map_location="cpu", weights_only=True, mmap=True)
    except Exception:  # noqa: BLE001 - anything unreadable is simply not a model here
        return None
    return doc.get("network") if isinstance(doc, dict) and doc.get("format") == FORMAT_NAME else None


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

"""Which dataset a model was trained on, and whether a store it is evaluated or explored on is that one.

A model records its dataset's catalog id (`dataset_id`, a random id the catalog draws once) beside the
store's path at training time (`data_root`). Measured on another store, a model's split names garments that
mean something else there (or nothing): eval and explore refuse unless the user named the store explicitly
(`--data`) and every garment they need is in it, and then say that they measure on another dataset.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from clothcli.errors import ModelError
from clothcli.store.catalog import Catalog


def trained_here(doc: dict[str, Any], catalog: Catalog) -> bool:
    """Whether the model was trained on this store (by catalog id; by path for a model or catalog without)."""
    model_id, store_id = doc.get("dataset_id"), catalog.catalog_id
    if model_id and store_id:
        return model_id == store_id
    root = doc.get("data_root")
    return bool(root) and Path(root).resolve() == Path(catalog.root).resolve()


def split_garments(doc: dict[str, Any]) -> list[int]:
    split = doc.get("split") or {}
    return sorted({int(g) for g in split.get("pool_garments", []) + split.get("test_garments", [])})


def check_model_dataset(doc: dict[str, Any], catalog: Catalog, explicit: bool, model_path: str | Path,
                        garments: list[int] | None = None) -> str | None:
    """None where the model was trained on this store; a warning line where it was not but the user named
    the store (--data) and all `garments` (default: the model's split) are in it; else ModelError."""
    if trained_here(doc, catalog):
        return None
    origin = f"{doc.get('data_root') or 'an unknown store'} (dataset id {doc.get('dataset_id') or 'not recorded'})"
    here = f"{catalog.root} (dataset id {catalog.catalog_id or 'not recorded'})"
    if not explicit:
        raise ModelError(f"{model_path} was trained on {origin}, not on {here}; pass --data DIR to name the "
                         "store to measure it on")
    needed = split_garments(doc) if garments is None else sorted(set(garments))
    missing = [g for g in needed if catalog.garment(g) is None]
    if missing or not needed:
        shown = ", ".join(map(str, missing[:8])) + (" ..." if len(missing) > 8 else "")
        raise ModelError(f"{model_path} was trained on {origin}; {here} lacks its garments "
                         f"{shown or '(its split names none)'} ({len(missing)} of {len(needed)})")
    return f"{model_path} was trained on {origin}; measuring it on another dataset, {here}"

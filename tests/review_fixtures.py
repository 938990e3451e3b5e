"""A small real dataset (SQLite catalog + HDF5 recordings) for the review and show tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from factories import make_record

from clothcli.store.catalog import Catalog
from clothcli.store.recording import iteration_filename, write_iteration

SESSION_ID = "g0042-c-test"


def build_dataset(root: Path, n: int = 4, garment_id: int = 42, session_id: str = SESSION_ID,
                  contacts: list[bool] | None = None) -> list[int]:
    """`n` iterations of one session (contact on even indices unless `contacts` says); their catalog ids."""
    contacts = contacts if contacts is not None else [i % 2 == 0 for i in range(n)]
    with Catalog.open(root) as catalog:
        catalog.ensure_garment(garment_id, "sim")
        catalog.create_session(session_id, garment_id, "collect", "test", 0, "test-0", n, {})
        ids = []
        for i, contact in enumerate(contacts):
            rec = make_record(garment_id=garment_id, session_id=session_id, iteration_index=i, contact=contact)
            rec.candidates_m = np.array([[0.01, -0.02, 0.015], [0.03, 0.0, 0.01]], np.float32)
            path = write_iteration(catalog.session_dir(garment_id, session_id) / iteration_filename(i), rec)
            ids.append(catalog.add_iteration(rec, path))
        catalog.set_session_status(session_id, "finished")
    return ids

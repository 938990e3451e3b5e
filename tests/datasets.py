"""A small real dataset (HDF5 files + SQLite catalog) written through the library, for store and CLI tests."""

from __future__ import annotations

from pathlib import Path

from factories import make_record

from clothcli.store.catalog import Catalog
from clothcli.store.recording import iteration_filename, write_iteration


def write_session(catalog: Catalog, garment_id: int, n_iterations: int, session_id: str | None = None,
                  no_contact: tuple[int, ...] = (), **record_kw) -> list[Path]:
    """One finished session of `n_iterations` indexed iterations; iterations in `no_contact` failed."""
    session_id = session_id or f"g{garment_id:04d}-c-test"
    catalog.ensure_garment(garment_id, source="sim")
    catalog.create_session(session_id, garment_id, "collect", "sim", seed=1, sensor_id="test-0",
                           planned_iterations=n_iterations, config={})
    paths = []
    for i in range(n_iterations):
        rec = make_record(garment_id=garment_id, session_id=session_id, iteration_index=i,
                          contact=i not in no_contact, **record_kw)
        path = write_iteration(catalog.session_dir(garment_id, session_id) / iteration_filename(i), rec)
        catalog.add_iteration(rec, path)
        paths.append(path)
    catalog.set_session_status(session_id, "finished")
    return paths


def small_dataset(root: Path) -> dict[int, list[Path]]:
    """Garment 42: 3 iterations (1 failed); garment 43: 2 iterations. Nothing reviewed or labelled."""
    with Catalog.open(root) as catalog:
        return {42: write_session(catalog, 42, 3, no_contact=(1,)), 43: write_session(catalog, 43, 2)}

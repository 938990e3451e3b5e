"""Which iterations a review command works on: by garment, by session, unreviewed or all."""

from __future__ import annotations

from clothcli.errors import CatalogError, ClothError
from clothcli.store.catalog import Catalog, IterationRow

WHICH = ("unreviewed", "all")


def select_iterations(catalog: Catalog, garment_id: int | None = None, session_id: str | None = None,
                      which: str = "unreviewed") -> list[IterationRow]:
    """The iterations in catalog order; an unknown garment or session is an error, not an empty queue."""
    if which not in WHICH:
        raise ClothError(f"selection {which!r} is not one of {', '.join(WHICH)}")
    if garment_id is not None and catalog.garment(garment_id) is None:
        raise CatalogError(f"no garment {garment_id} in the catalog at {catalog.root}")
    if session_id is not None:
        session = catalog.session(session_id)
        if session is None:
            raise CatalogError(f"no session {session_id!r} in the catalog at {catalog.root}")
        if garment_id is not None and int(session["garment_id"]) != int(garment_id):
            raise CatalogError(f"session {session_id} is of garment {session['garment_id']}, not {garment_id}")
    rows = catalog.iterations(garment_id=garment_id, session_id=session_id)
    if which == "unreviewed":
        rows = [r for r in rows if r.review_verdict is None]
    return rows


def resolve_refs(catalog: Catalog, refs: list[str]) -> list[IterationRow]:
    """Every ITER (id, SESSION/INDEX or .h5 path) resolved before anything is written: all or an error."""
    if not refs:
        raise ClothError("name at least one iteration (an id, SESSION/INDEX, or a .h5 path)")
    return [catalog.iteration(ref) for ref in refs]

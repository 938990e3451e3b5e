"""Recording verdicts: a person's, a batch of them, or the automatic one accepted in bulk."""

from __future__ import annotations

from dataclasses import dataclass

from clothcli.errors import ClothError
from clothcli.store.catalog import VERDICT_WITHDRAWN, VERDICTS, Catalog, IterationRow

SOURCE_PERSON = "person"
SOURCE_AUTO = "auto"


def auto_verdict(row: IterationRow) -> str:
    """The automatic verdict of an iteration: its recorded contact judgement."""
    return "valid" if row.contact else "invalid"


def check_verdict(text: str) -> str:
    verdict = text.strip().lower()
    if verdict not in VERDICTS:
        raise ClothError(f"verdict {text!r} is not one of {', '.join(VERDICTS)}")
    return verdict


def set_verdicts(catalog: Catalog, rows: list[IterationRow], verdict: str, author: str = "",
                 note: str = "", notes: dict[int, str] | None = None) -> list[int]:
    """One person's verdict on every row, in one transaction; the new review ids. History keeps the old ones.

    `notes` gives some rows their own note (by iteration id) instead of `note`.
    """
    verdict = check_verdict(verdict)
    notes = notes or {}
    return catalog.add_reviews([(r.id, verdict, SOURCE_PERSON, author, notes.get(r.id, note)) for r in rows])


def accept_auto(catalog: Catalog, rows: list[IterationRow], author: str = "") -> dict[str, int]:
    """The automatic verdict for each still unreviewed row, recorded with source 'auto'."""
    todo = [r for r in rows if r.review_verdict is None]
    catalog.add_reviews([(r.id, auto_verdict(r), SOURCE_AUTO, author, "accepted automatic verdict") for r in todo])
    counts = {"valid": 0, "invalid": 0}
    for r in todo:
        counts[auto_verdict(r)] += 1
    counts["already reviewed"] = len(rows) - len(todo)
    return counts


@dataclass
class UndoResult:
    review_ids: dict[int, int]  # iteration id -> the review that restored its earlier state
    conflicts: list[int]  # iterations reviewed by someone else since: left as they are


def undo_reviews(catalog: Catalog, undo: list[tuple[int, int]], author: str = "") -> UndoResult:
    """Take back reviews (iteration_id, review_id): each iteration returns to its state before that review.

    Nothing is deleted: a new review restores the earlier verdict (same verdict and source), or withdraws
    the verdict where there was none. An iteration whose latest review is no longer the one undone (another
    tab or a terminal review decided since) is left alone and reported, so no one's verdict is overridden.
    """
    rows, expect, conflicts = [], {}, []
    for iteration_id, review_id in undo:
        history = catalog.review_history(iteration_id)
        if not history or int(history[-1]["id"]) != int(review_id):
            conflicts.append(int(iteration_id))
            continue
        before = history[-2] if len(history) > 1 else None
        note = f"undo of review #{review_id}"
        if before is None or before["verdict"] == VERDICT_WITHDRAWN:
            rows.append((int(iteration_id), VERDICT_WITHDRAWN, SOURCE_PERSON, author, note))
        else:
            rows.append((int(iteration_id), before["verdict"], before["source"], author,
                         f"{note}: back to #{before['id']}"))
        expect[int(iteration_id)] = int(review_id)
    ids = catalog.add_reviews(rows, expect_latest=expect) if rows else []
    done = {row[0]: rid for row, rid in zip(rows, ids, strict=True) if rid is not None}
    conflicts += [row[0] for row, rid in zip(rows, ids, strict=True) if rid is None]
    return UndoResult(done, conflicts)

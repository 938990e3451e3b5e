"""Recording verdicts: a person's, a batch of them, or the automatic one accepted in bulk."""

from __future__ import annotations

from clothcli.errors import ClothError
from clothcli.store.catalog import VERDICTS, Catalog, IterationRow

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
                 note: str = "") -> int:
    """One person's verdict on every row, in one transaction. Earlier verdicts stay in the history."""
    verdict = check_verdict(verdict)
    catalog.add_reviews([(r.id, verdict, SOURCE_PERSON, author, note) for r in rows])
    return len(rows)


def accept_auto(catalog: Catalog, rows: list[IterationRow], author: str = "") -> dict[str, int]:
    """The automatic verdict for each still unreviewed row, recorded with source 'auto'."""
    todo = [r for r in rows if r.review_verdict is None]
    catalog.add_reviews([(r.id, auto_verdict(r), SOURCE_AUTO, author, "accepted automatic verdict") for r in todo])
    counts = {"valid": 0, "invalid": 0}
    for r in todo:
        counts[auto_verdict(r)] += 1
    counts["already reviewed"] = len(rows) - len(todo)
    return counts

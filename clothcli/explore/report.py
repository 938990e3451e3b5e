"""Table III as rows, JSON and Markdown (the CLI renders the same rows as Rich tables)."""

from __future__ import annotations

import json
from dataclasses import asdict
from typing import Any

from clothcli.explore.compare import Comparison
from clothcli.explore.evaluate import TableThree


def _fmt(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"


def table_rows(t: TableThree) -> tuple[list[str], list[list[str]]]:
    """The paper's layout: property, chance, without re-trial, with re-trial, with re-trial on easy
    garments, and (with --fuse) fused."""
    header = ["Property", "Chance", "Without re-trial", "With re-trial", "With re-trial, easy garments"]
    if t.settings.fuse:
        header.append("Fused (beyond the paper)")
    easy = t.easy_garments
    rows = []
    for key, name in t.names.items():
        row = [name, _fmt(t.chance[key]), _fmt(t.accuracy("first", key)), _fmt(t.accuracy("retrial", key)),
               _fmt(t.accuracy("retrial", key, easy) if easy else None)]
        if t.settings.fuse:
            row.append(_fmt(t.accuracy("fused", key)))
        rows.append(row)
    mean = ["Mean", _fmt(sum(t.chance.values()) / len(t.chance)), _fmt(t.mean_accuracy("first")),
            _fmt(t.mean_accuracy("retrial")), _fmt(t.mean_accuracy("retrial", easy) if easy else None)]
    if t.settings.fuse:
        mean.append(_fmt(t.mean_accuracy("fused")))
    rows.append(mean)
    return header, rows


def comparison_rows(c: Comparison) -> tuple[list[str], list[list[str]]]:
    header = ["Grip choice", "Grips", "Contact", "Contact rate", "Held rate"]
    rows = [[name, str(c.grips), str(c.contacts[which]), _fmt(c.rate(which)), _fmt(c.rate(which, held=True))]
            for which, name in (("policy", c.policy), ("baseline", c.baseline))]
    return header, rows


def to_dict(t: TableThree) -> dict[str, Any]:
    easy = t.easy_garments
    columns = {"without_retrial": ("first", None), "with_retrial": ("retrial", None),
               "with_retrial_easy": ("retrial", easy), "fused": ("fused", None)}
    return {
        "garments": t.garments, "repeats": t.repeats, "seed": t.seed, "threshold": t.settings.threshold,
        "stop_on": t.settings.rule,
        "max_trials": t.settings.max_trials, "explorations": len(t.outcomes), "mean_trials": t.mean_trials,
        "easy_garments": easy, "easy_share": t.easy_share, "confident_share": t.confident_share,
        "bad_grip_share": t.bad_grip_share, "bad_grip_auroc": t.bad_grip_auroc,
        "washing_auroc": t.washing_auroc,
        "trials_by_garment": {str(g): v for g, v in t.trials_by_garment().items()},
        "properties": [{"key": key, "name": name, "chance": t.chance[key],
                        **{col: (t.accuracy(c, key, g) if g is None or g else None)
                           for col, (c, g) in columns.items()}} for key, name in t.names.items()],
        "mean_accuracy": {col: (t.mean_accuracy(c, g) if g is None or g else None)
                          for col, (c, g) in columns.items()},
        "comparison": None if t.comparison is None else {
            **asdict(t.comparison), "sign_test_p": t.comparison.p_value,
            "contact_rate": {w: t.comparison.rate(w) for w in ("policy", "baseline")},
            "held_rate": {w: t.comparison.rate(w, held=True) for w in ("policy", "baseline")}},
        "explorations_log": [asdict(o) for o in t.outcomes],
    }


def to_json(t: TableThree) -> str:
    return json.dumps(to_dict(t), indent=1)


def _markdown_table(header: list[str], rows: list[list[str]]) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
            + ["| " + " | ".join(r) + " |" for r in rows])


def to_markdown(t: TableThree) -> str:
    out = _markdown_table(*table_rows(t)) + ["", t.summary_line() + "."]
    if t.comparison is not None:
        out += [""] + _markdown_table(*comparison_rows(t.comparison)) + ["", t.comparison.summary_line() + "."]
    return "\n".join(out) + "\n"

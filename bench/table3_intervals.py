"""Table III's raises with their uncertainty, and the stop rule's AUROC per poor-grip cause.

    .venv/bin/python bench/table3_intervals.py table3.json [--resamples 4000] [--seed 0]

Reads `clothcli explore --evaluate --json-out` (its `explorations_log`). The raise of re-trial (and of
fusing) over the first trial is a difference of two means over the same explorations; its 95 % interval
is a bootstrap over the garments, each garment's explorations drawn together, since explorations of one
garment share its labels and are not independent. The AUROC per cause ranks the good grips against the
trials of that cause alone (a trial with two causes counts for both), by the stop rule's confidence. Then
what re-trial has to work with: how often the first trial misses or grips poorly, how right the network is
after each, and the share of good and of poor grips the stop rule passes at the run's threshold.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from clothcli.learn.calibration import auroc

COLUMNS = {"retrial": "re-trial", "fused": "fused"}


def mean_accuracy(log: list[dict], column: str) -> float:
    """Table III's mean: per property the share of explorations answered right, averaged over properties."""
    keys = sorted({k for o in log for k in o["correct"][column]})
    return float(np.mean([np.mean([o["correct"][column][k] for o in log if k in o["correct"][column]])
                          for k in keys]))


def raise_interval(log: list[dict], column: str, resamples: int, rng: np.random.Generator
                   ) -> tuple[float, float, float]:
    """(raise over the first trial, 2.5 %, 97.5 %): a bootstrap over garments."""
    by_garment: dict[int, list[dict]] = {}
    for o in log:
        by_garment.setdefault(int(o["garment_id"]), []).append(o)
    garments = sorted(by_garment)
    point = mean_accuracy(log, column) - mean_accuracy(log, "first")
    draws = []
    for _ in range(resamples):
        sample = [o for g in rng.choice(garments, size=len(garments)) for o in by_garment[int(g)]]
        draws.append(mean_accuracy(sample, column) - mean_accuracy(sample, "first"))
    low, high = np.percentile(draws, [2.5, 97.5])
    return point, float(low), float(high)


def auroc_by_cause(log: list[dict]) -> dict[str, tuple[float | None, int]]:
    """Cause → (AUROC of good grips against that cause's trials, number of that cause's trials)."""
    graded = [(float(conf), str(quality)) for o in log for conf, _, quality in o["contact_trials"] if quality]
    good = [c for c, q in graded if q == "good"]
    causes = sorted({cause for _, q in graded if q != "good" for cause in q.split("+")})
    out = {}
    for cause in causes:
        poor = [c for c, q in graded if q != "good" and cause in q.split("+")]
        scores = np.array(good + poor)
        out[cause] = (auroc(scores, np.arange(len(scores)) < len(good)), len(poor))
    return out


def first_trials(log: list[dict], threshold: float) -> dict[str, float | None]:
    """What re-trial has to work with: how often the first trial misses or grips poorly, how right the
    network is after each, and how often the stop rule passes a good or a poor grip (all contact trials)."""
    def share(values: list[bool]) -> float | None:
        return float(np.mean(values)) if values else None

    def right(o: dict) -> float:
        return float(np.mean(list(o["correct"]["first"].values())))

    hit = [o for o in log if o["contacts"] and o["contacts"][0]]
    missed = [o for o in log if not (o["contacts"] and o["contacts"][0])]
    graded = [(float(c), str(q)) for o in log for c, _, q in o["contact_trials"] if q]
    return {"trials_with_contact": share([c for o in log for c in o["contacts"]]),
            "first_missed": len(missed) / len(log),
            "first_poor_of_contact": share([o["contact_trials"][0][2] not in ("good", "") for o in hit]),
            "first_right_after_contact": float(np.mean([right(o) for o in hit])) if hit else None,
            "first_right_after_miss": float(np.mean([right(o) for o in missed])) if missed else None,
            "passes_good": share([c >= threshold for c, q in graded if q == "good"]),
            "passes_poor": share([c >= threshold for c, q in graded if q != "good"])}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("table3", type=Path, help="`explore --evaluate --json-out` output")
    parser.add_argument("--resamples", type=int, default=4000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    try:
        doc = json.loads(args.table3.read_text())
        log = doc["explorations_log"]
    except (OSError, ValueError, KeyError, TypeError) as exc:
        print(f"{args.table3}: not an `explore --evaluate --json-out` file ({exc})", file=sys.stderr)
        return 2
    if not log or args.resamples < 1:
        print(f"{args.table3}: no explorations to resample" if not log else "--resamples must be at least 1",
              file=sys.stderr)
        return 2
    rng = np.random.default_rng(args.seed)
    garments = len({o["garment_id"] for o in log})
    print(f"{len(log)} explorations of {garments} garments; first trial {mean_accuracy(log, 'first'):.3f}")
    for column, name in COLUMNS.items():
        point, low, high = raise_interval(log, column, args.resamples, rng)
        print(f"{name} minus first: {point:+.3f} (95 % over garments {low:+.3f} to {high:+.3f})")
    for name, value in first_trials(log, float(doc.get("threshold", 0.75))).items():
        print(f"{name.replace('_', ' ')}: " + ("–" if value is None else f"{value:.2f}"))
    for cause, (area, n) in auroc_by_cause(log).items():
        print(f"AUROC good against {cause} ({n} trials): " + ("–" if area is None else f"{area:.2f}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Table II as mean ± sd over training seeds, with the shortcut baselines beside the networks.

    .venv/bin/python bench/table2_spread.py --eval t2_s0.json t2_s1.json t2_s2.json \
        --audit audit_s0.json audit_s1.json audit_s2.json [--markdown t2_spread.md]

Each `--eval` file is `clothcli eval --json` of one seed's models (image and video), each `--audit` file
`bench/audit_shortcuts.py --json` on that seed's split. Prints one row per property: chance, the unseen
majority-class rate, the three logistic-regression baselines and the networks, seen and unseen.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

BASELINES = ("scalars", "image stats", "both")


def _cell(values: list[float | None]) -> str:
    values = [v for v in values if v is not None]
    if not values:
        return "–"
    if len(values) == 1:
        return f"{values[0]:.2f}"
    return f"{np.mean(values):.2f} ± {np.std(values, ddof=1):.2f}"


def _mean(d: dict[str, float | None]) -> float | None:
    values = [v for v in d.values() if v is not None]
    return float(np.mean(values)) if values else None


def spread_table(evals: list[list[dict]], audits: list[dict]) -> str:
    first = next(m for m in evals[0] if m["network"] != "depth")
    keys, names, chance = list(first["names"]), first["names"], first["chance"]
    inputs = [m["input"] for m in evals[0] if m["network"] != "depth"]
    acc: dict[str, dict[str, dict[str, list]]] = {}  # column → set → key → values over seeds
    for run in evals:
        for m in run:
            if m["network"] == "depth":
                continue
            col = acc.setdefault(f"CNN {m['input']}", {"seen": {}, "unseen": {}})
            for s in ("seen", "unseen"):
                for h in m["scores"][s]:
                    col[s].setdefault(h["key"], []).append(h["accuracy"])
                col[s].setdefault("_mean", []).append(m[f"mean_accuracy_{s}"])
                col[s].setdefault("_ece", []).append(m.get(f"mean_ece_{s}"))
    for a in audits:
        for name in BASELINES:
            col = acc.setdefault(f"LR {name}", {"seen": {}, "unseen": {}})
            for s in ("seen", "unseen"):
                for k in keys:
                    col[s].setdefault(k, []).append(a["accuracy"][name][s].get(k))
                col[s].setdefault("_mean", []).append(_mean(a["accuracy"][name][s]))
        maj = acc.setdefault("Majority", {"seen": {}, "unseen": {}})
        for s in ("seen", "unseen"):
            for k in keys:
                maj[s].setdefault(k, []).append(a["majority"][s].get(k))
            maj[s].setdefault("_mean", []).append(_mean(a["majority"][s]))
    order = ["Majority"] + [f"LR {n}" for n in BASELINES if f"LR {n}" in acc] + [f"CNN {i}" for i in inputs]
    order = [c for c in order if c in acc]
    header = ["Property", "Chance"] + [f"{c} seen" for c in order] + [f"{c} unseen" for c in order]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for k in keys:
        row = [names[k], f"{chance[k]:.2f}"] + [_cell(acc[c]["seen"].get(k, [])) for c in order]
        row += [_cell(acc[c]["unseen"].get(k, [])) for c in order]
        lines.append("| " + " | ".join(row) + " |")
    row = ["Mean", f"{np.mean(list(chance.values())):.2f}"] + [_cell(acc[c]["seen"]["_mean"]) for c in order]
    row += [_cell(acc[c]["unseen"]["_mean"]) for c in order]
    lines.append("| " + " | ".join(row) + " |")
    cnn = [c for c in order if c.startswith("CNN")]
    row = ["ECE (calibrated)", "–"] + [_cell(acc[c]["seen"]["_ece"]) if c in cnn else "" for c in order]
    row += [_cell(acc[c]["unseen"]["_ece"]) if c in cnn else "" for c in order]
    lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append(f"{len(evals)} training seed(s); mean ± sd (sample) over seeds")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--eval", nargs="+", type=Path, required=True)
    ap.add_argument("--audit", nargs="*", type=Path, default=[])
    ap.add_argument("--markdown", type=Path)
    args = ap.parse_args(argv)
    try:
        text = spread_table([json.loads(p.read_text()) for p in args.eval],
                            [json.loads(p.read_text()) for p in args.audit])
    except (OSError, ValueError, KeyError, StopIteration) as exc:
        print(f"table2_spread: {exc}", file=sys.stderr)
        return 1
    print(text, end="")
    if args.markdown:
        args.markdown.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

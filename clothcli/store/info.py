"""`data info`: what the dataset holds per garment (sessions, iterations by review state, labels)."""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

from clothcli.schema import Schema
from clothcli.store.catalog import LEARNING_KINDS, Catalog


@dataclass
class GarmentSummary:
    garment_id: int
    source: str
    sessions: int = 0
    iterations: int = 0
    valid: int = 0  # reviewed valid
    invalid: int = 0  # reviewed invalid
    unreviewed: int = 0
    usable: int = 0  # effective_valid (the verdict, else the automatic one) in collect/import sessions
    explore_trials: int = 0  # iterations of explore sessions: counted above, not used for learning by default
    frames: int = 0
    session_kinds: dict[str, int] = field(default_factory=dict)  # kind → sessions
    labelled: int = 0  # properties with a current label (under this schema)
    missing_labels: int = 0  # properties without one
    label_kinds: dict[str, int] = field(default_factory=dict)  # kind → properties it decides

    @property
    def label_state(self) -> str:
        """'complete' (every property), 'partial' or 'none'."""
        if not self.labelled:
            return "none"
        return "partial" if self.missing_labels else "complete"


@dataclass
class DatasetSummary:
    garments: list[GarmentSummary]
    schema_hash: str

    def total(self) -> GarmentSummary:
        """Column sums over all garments (labelled = garments with every property labelled)."""
        tot = GarmentSummary(garment_id=-1, source="")
        for g in self.garments:
            for name in _SUMMED:
                setattr(tot, name, getattr(tot, name) + getattr(g, name))
        tot.labelled = sum(g.label_state == "complete" for g in self.garments)
        return tot


_SUMMED = ("sessions", "iterations", "valid", "invalid", "unreviewed", "usable", "explore_trials", "frames")


def dataset_summary(catalog: Catalog, schema: Schema) -> DatasetSummary:
    by_id = {int(g["garment_id"]): GarmentSummary(int(g["garment_id"]), g["source"]) for g in catalog.garments()}
    kind_of: dict[str, str] = {}
    for s in catalog.sessions():
        g = by_id.setdefault(int(s["garment_id"]), GarmentSummary(int(s["garment_id"]), "?"))
        g.sessions += 1
        g.session_kinds[s["kind"]] = g.session_kinds.get(s["kind"], 0) + 1
        kind_of[s["session_id"]] = s["kind"]
    for row in catalog.iterations():
        g = by_id.setdefault(row.garment_id, GarmentSummary(row.garment_id, "?"))
        g.iterations += 1
        g.frames += row.n_frames
        setattr(g, row.review_state, getattr(g, row.review_state) + 1)
        if kind_of.get(row.session_id) in LEARNING_KINDS:
            g.usable += row.effective_valid
        elif kind_of.get(row.session_id) == "explore":
            g.explore_trials += 1
    n_props = len(schema.properties)
    for g in by_id.values():
        rows = catalog.label_rows(g.garment_id, schema)
        g.labelled = len(rows)
        g.missing_labels = n_props - len(rows)
        g.label_kinds = dict(Counter(r["kind"] for r in rows.values()))
    return DatasetSummary(sorted(by_id.values(), key=lambda g: g.garment_id), schema.content_hash)

"""One iteration opened for a person to look at: the record, its catalog row, the contact analysis.

The contact measure is recomputed on the frames (`judge_contact`) to find the max-contact frame and the
per-frame touched share; the automatic verdict shown is the one recorded at collection time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.errors import CatalogError
from clothcli.perception.contact import ContactVerdict, judge_contact
from clothcli.store.catalog import Catalog, IterationRow
from clothcli.store.recording import IterationRecord, read_iteration


@dataclass
class Inspection:
    rec: IterationRecord
    path: Path
    row: IterationRow | None  # None for a file that is not in the catalog
    analysis: ContactVerdict
    history: list[dict[str, Any]] = field(default_factory=list)

    @property
    def ref(self) -> str:
        return self.rec.iteration_id

    @property
    def max_contact_time_s(self) -> float:
        i = self.analysis.max_contact_index
        return float(self.rec.frame_time_s[i]) if i >= 0 else float("nan")


def inspect_row(catalog: Catalog, row: IterationRow) -> Inspection:
    path = catalog.iteration_path(row)
    rec = read_iteration(path)
    return Inspection(rec, path, row, judge_contact(rec.frames_rgb, rec.background_rgb),
                      catalog.review_history(row.id))


def inspect_file(path: Path) -> Inspection:
    rec = read_iteration(path)
    return Inspection(rec, path, None, judge_contact(rec.frames_rgb, rec.background_rgb))


def inspect_ref(catalog: Catalog | None, ref: str) -> Inspection:
    """By catalog reference; a .h5 file that the catalog does not index is still shown from the file."""
    if catalog is not None:
        try:
            return inspect_row(catalog, catalog.iteration(ref))
        except CatalogError:
            if not (ref.endswith(".h5") and Path(ref).is_file()):
                raise
    if ref.endswith(".h5") and Path(ref).is_file():
        return inspect_file(Path(ref))
    raise CatalogError(f"no iteration {ref!r}: no catalog here, and not an existing .h5 file")


def review_text(insp: Inspection) -> str:
    row = insp.row
    if row is None:
        return "not in catalog"
    if row.review_verdict is None:
        return "unreviewed"
    return f"{row.review_verdict} ({row.review_source})"


def effective_text(insp: Inspection) -> str:
    row = insp.row
    valid = row.effective_valid if row is not None else insp.rec.contact
    return "VALID" if valid else "INVALID"


def auto_text(rec: IterationRecord) -> str:
    return f"{'contact' if rec.contact else 'no contact'} (score {rec.contact_score:.3f})"


def sheet_title(insp: Inspection) -> str:
    rec, row = insp.rec, insp.row
    ident = f"id {row.id}  ·  " if row is not None else ""
    return (f"{insp.ref}  ·  {ident}garment {rec.garment_id}  —  automatic: {auto_text(rec)}  ·  "
            f"review: {review_text(insp)}  ·  effective: {effective_text(insp)}")


def attributes(insp: Inspection) -> list[tuple[str, str]]:
    """The iteration's attributes as (name, value) text, units in the names."""
    rec, row, a = insp.rec, insp.row, insp.analysis
    t = np.asarray(rec.frame_time_s, np.float64)
    grip = np.asarray(rec.grip_point_m, np.float64) * 1000.0
    out: list[tuple[str, str]] = []
    if row is not None:
        out.append(("catalog id", str(row.id)))
    out += [
        ("iteration", insp.ref),
        ("garment", str(rec.garment_id)),
        ("file", str(row.path if row is not None else insp.path)),
        ("rig / sensor", f"{rec.rig_name} / {rec.sensor_id}"),
        ("started (UTC)", rec.started_at),
        ("outcome", rec.outcome + (f" ({rec.fault_reason})" if rec.fault_reason else "")),
        ("automatic verdict", auto_text(rec)),
        ("review", review_text(insp)),
        ("effective success", effective_text(insp)),
        ("frames / fps", f"{rec.n_frames} / {rec.fps:g}"),
        ("closure duration (s)", f"{float(t[-1] - t[0]):.3f}" if len(t) else "-"),
        ("max contact frame", f"#{a.max_contact_index} at {insp.max_contact_time_s:.3f} s" if len(t) else "-"),
        ("touched share max (%)", f"{100 * a.score:.1f}"),
        ("force max (N)", _stat(rec.gripper_force_n, np.nanmax)),
        ("width start→end (mm)", _range(rec.gripper_width_mm)),
        ("grip point x,y,z (mm)", ", ".join(f"{v:.1f}" for v in grip)),
        ("gripper yaw (deg)", f"{math.degrees(rec.gripper_yaw_rad):.1f}"),
        ("descent z (mm)", "-" if math.isnan(rec.descent_z_m) else f"{1000 * rec.descent_z_m:.1f}"),
        ("depth patch (mm)", f"{1000 * rec.depth_patch_size_m:.0f} square, {rec.depth_patch_m.shape[0]} px"),
        ("wrinkle candidates", "-" if rec.candidates_m is None else str(len(rec.candidates_m))),
    ]
    for key, value in sorted(rec.attrs.items()):
        out.append((f"x_{key}", f"{value:.4g}" if isinstance(value, float | np.floating) else str(value)))
    for review in insp.history:
        note = f" — {review['note']}" if review.get("note") else ""
        out.append((f"review #{review['id']}", f"{review['verdict']} by {review['author']} ({review['source']}) "
                                               f"{review['created_at']}{note}"))
    return out


def _stat(values: np.ndarray, fn: Any) -> str:
    return f"{float(fn(values)):.1f}" if len(values) else "-"


def _range(values: np.ndarray) -> str:
    return f"{float(values[0]):.1f} → {float(values[-1]):.1f}" if len(values) else "-"

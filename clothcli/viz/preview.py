"""The review preview: one wide, short picture that fits a terminal, so a verdict takes one glance.

Left: the max-contact GelSight frame, large. Middle: a strip of the closure's frames in time order.
Right: the depth patch with the grip point and the gripper angle.
"""

from __future__ import annotations

import math
from pathlib import Path

from matplotlib.figure import Figure

from clothcli.perception.contact import ContactVerdict
from clothcli.store.recording import IterationRecord
from clothcli.viz import draw

STRIP_ROWS, STRIP_COLS = 2, 4
PREVIEW_SIZE_IN = (13.0, 4.2)
PREVIEW_DPI = 80


def render_preview(rec: IterationRecord, verdict: ContactVerdict, out_path: str | Path) -> Path:
    fig = Figure(figsize=PREVIEW_SIZE_IN, dpi=PREVIEW_DPI, layout="constrained")
    outer = fig.add_gridspec(1, 3, width_ratios=[1.3, 2.6, 1.25])
    mc = verdict.max_contact_index
    ax = fig.add_subplot(outer[0])
    if mc >= 0:
        draw.draw_frame(ax, rec.frames_rgb[mc], "MAX CONTACT " + draw.frame_title(rec, mc), highlight=True,
                        fontsize=10)
    else:
        ax.axis("off")
        ax.text(0.5, 0.5, "no frames", ha="center", va="center")
    strip = outer[1].subgridspec(STRIP_ROWS, STRIP_COLS, wspace=0.03, hspace=0.12)
    shown = draw.sample_frame_indices(rec.n_frames, STRIP_ROWS * STRIP_COLS, mc)
    for slot in range(STRIP_ROWS * STRIP_COLS):
        sub = fig.add_subplot(strip[slot // STRIP_COLS, slot % STRIP_COLS])
        if slot < len(shown):
            i = shown[slot]
            draw.draw_frame(sub, rec.frames_rgb[i], draw.frame_title(rec, i, with_force=False), i == mc, fontsize=9)
        else:
            sub.axis("off")
    ax = fig.add_subplot(outer[2])
    draw.draw_depth_patch(ax, rec, candidates=False, colorbar=False, legend=False, fontsize=9)
    ax.set_title(f"depth patch: grip +, gripper yaw {math.degrees(rec.gripper_yaw_rad):.0f}°", fontsize=10)
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out

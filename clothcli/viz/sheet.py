"""The contact sheet: everything a person needs to judge one iteration, on one PNG.

Layout (16 x 10 in): the frames grid (evenly spaced over the closure, the max-contact frame boxed red,
each with its index, time, force and width), the background and the change map at max contact on the
right; below, the depth patch (mm, centred on the grip point) with the wrinkle candidates, the grip
point and the gripper angle, the width / force / touched-share curves over time, and the attributes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.figure import Figure

from clothcli.perception.contact import DEFAULT_AREA_THRESHOLD, ContactVerdict
from clothcli.store.recording import IterationRecord
from clothcli.viz import draw, frames

GRID_ROWS, GRID_COLS = 3, 6
SHEET_SIZE_IN = (16.0, 11.5)
SHEET_DPI = 110
MAX_ATTRIBUTE_LINES = 32


def render_contact_sheet(rec: IterationRecord, verdict: ContactVerdict, title: str,
                         attributes: list[tuple[str, str]], out_path: str | Path,
                         area_threshold: float = DEFAULT_AREA_THRESHOLD) -> Path:
    """Draw the sheet of `rec` to `out_path` (PNG) and return the path."""
    fig = Figure(figsize=SHEET_SIZE_IN, dpi=SHEET_DPI, layout="constrained")
    fig.suptitle(title, fontsize=13, fontweight="bold")
    outer = fig.add_gridspec(2, 1, height_ratios=[1.25, 1.0])
    top = outer[0].subgridspec(1, 2, width_ratios=[GRID_COLS, 1.35])
    bottom = outer[1].subgridspec(1, 3, width_ratios=[1.15, 1.5, 1.05])

    shown = _draw_frames_grid(fig, top[0], rec, verdict.max_contact_index)
    _draw_reference_column(fig, top[1], rec, verdict.max_contact_index)

    draw.draw_depth_patch(fig.add_subplot(bottom[0]), rec)
    fig.axes[-1].set_title(f"depth patch {1000 * rec.depth_patch_size_m:.0f} mm square", fontsize=10)

    series = bottom[1].subgridspec(2, 1, hspace=0.05)
    ax_force = fig.add_subplot(series[0])
    mc = verdict.max_contact_index
    draw.draw_width_force(ax_force, rec, float(rec.frame_time_s[mc]) if mc >= 0 else None)
    ax_force.set_title("gripper during the closure", fontsize=10)
    ax_share = fig.add_subplot(series[1], sharex=ax_force)
    draw.draw_contact_share(ax_share, rec, np.asarray(verdict.frame_scores), area_threshold, mc, shown)
    ax_force.tick_params(labelbottom=False)

    _draw_attributes(fig.add_subplot(bottom[2]), attributes)

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, format="png")
    return out


def _draw_frames_grid(fig: Figure, spec, rec: IterationRecord, max_contact_index: int) -> list[int]:
    grid = spec.subgridspec(GRID_ROWS, GRID_COLS, wspace=0.04, hspace=0.1)
    shown = draw.sample_frame_indices(rec.n_frames, GRID_ROWS * GRID_COLS, max_contact_index)
    for slot in range(GRID_ROWS * GRID_COLS):
        ax = fig.add_subplot(grid[slot // GRID_COLS, slot % GRID_COLS])
        if slot >= len(shown):
            ax.axis("off")
            continue
        i = shown[slot]
        highlight = i == max_contact_index
        title = draw.frame_title(rec, i) + ("\nMAX CONTACT" if highlight else "")
        draw.draw_frame(ax, rec.frames_rgb[i], title, highlight)
    if rec.n_frames == 0:
        fig.add_subplot(grid[:, :]).text(0.5, 0.5, "no GelSight frames recorded", ha="center", va="center")
    return shown


def _draw_reference_column(fig: Figure, spec, rec: IterationRecord, max_contact_index: int) -> None:
    col = spec.subgridspec(2, 1, hspace=0.15)
    draw.draw_frame(fig.add_subplot(col[0]), rec.background_rgb, "background\n(sensor, no contact)")
    ax = fig.add_subplot(col[1])
    if max_contact_index >= 0:
        change_pct = frames.change_percent(rec.frames_rgb[max_contact_index], rec.background_rgb)
        scale_pct = frames.change_scale_pct(change_pct)
        ax.imshow(frames.change_rgb(change_pct, scale_pct))
        colours = ScalarMappable(Normalize(0.0, scale_pct), ListedColormap(frames.magma_lut_rgb() / 255.0))
        cb = fig.colorbar(colours, ax=ax, fraction=0.046, pad=0.03)
        cb.set_label("change vs background (%)", fontsize=7)
        cb.ax.tick_params(labelsize=6)
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(f"change at max contact #{max_contact_index}", fontsize=8)


def _draw_attributes(ax, attributes: list[tuple[str, str]]) -> None:
    ax.axis("off")
    ax.set_title("attributes", fontsize=10)
    if len(attributes) > MAX_ATTRIBUTE_LINES:  # a long review history must not squeeze the pictures
        hidden = len(attributes) - MAX_ATTRIBUTE_LINES + 1
        attributes = attributes[: MAX_ATTRIBUTE_LINES - 1] + [("…", f"{hidden} more (clothcli show)")]
    width = max((len(k) for k, _ in attributes), default=0)
    lines = [f"{k.ljust(width)}  {_clip(v)}" for k, v in attributes]
    ax.text(0.0, 1.0, "\n".join(lines), family="monospace", fontsize=7.5, va="top", ha="left",
            transform=ax.transAxes)


def _clip(text: str, limit: int = 44) -> str:
    return text if len(text) <= limit else text[: limit - 1] + "…"

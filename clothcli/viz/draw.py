"""Drawing pieces shared by the contact sheet and the review preview: frames, depth patch, time series.

The depth patch is drawn in millimetres relative to the grip point (the patch is centred on it, rows
along world +y, columns along world +x), so candidates and the gripper can be placed in world units.
The gripper is drawn as its closing axis at `gripper_yaw_rad` from world +x, with the two finger pads
at the opening width the closure started from.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Rectangle

from clothcli.store.recording import IterationRecord
from clothcli.viz.frames import MAX_CONTACT_RGB, fit_width, sample_frame_indices

__all__ = ["sample_frame_indices", "fit_width", "draw_frame", "draw_depth_patch", "draw_width_force",
           "draw_contact_share", "frame_title"]

MAX_CONTACT_COLOUR = "#{:02x}{:02x}{:02x}".format(*MAX_CONTACT_RGB)
GRIP_COLOUR = "#ff7f0e"
CANDIDATE_COLOUR = "#ff3fd0"  # magenta: visible on viridis and on white


def draw_frame(ax: Axes, frame: np.ndarray, title: str, highlight: bool = False, fontsize: float = 8,
               max_width_px: int = 320) -> None:
    """One GelSight frame without ticks; the max-contact frame gets a red border and a red title."""
    ax.imshow(fit_width(frame, max_width_px), interpolation="antialiased")
    ax.set_xticks([])
    ax.set_yticks([])
    colour = MAX_CONTACT_COLOUR if highlight else "black"
    ax.set_title(title, fontsize=fontsize, color=colour, fontweight="bold" if highlight else "normal")
    for spine in ax.spines.values():
        spine.set_edgecolor(colour)
        spine.set_linewidth(3 if highlight else 0.5)


def frame_title(rec: IterationRecord, index: int, with_force: bool = True) -> str:
    t_s = float(rec.frame_time_s[index]) if len(rec.frame_time_s) else float("nan")
    text = f"#{index}  t={t_s:.3f} s"
    if with_force and len(rec.gripper_force_n):
        text += f"\n{float(rec.gripper_force_n[index]):.1f} N · {float(rec.gripper_width_mm[index]):.1f} mm"
    return text


def patch_half_mm(rec: IterationRecord) -> float:
    return float(rec.depth_patch_size_m) * 1000.0 / 2.0


def draw_depth_patch(ax: Axes, rec: IterationRecord, candidates: bool = True, colorbar: bool = True,
                     legend: bool = True, fontsize: float = 8) -> None:
    """Heights of the patch (mm), the wrinkle candidates, the chosen grip point and the gripper angle."""
    half = patch_half_mm(rec)
    height_mm = np.asarray(rec.depth_patch_m, np.float64) * 1000.0
    finite = height_mm[np.isfinite(height_mm)]
    cmap = _cmap_with_nan()
    vmin, vmax = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    im = ax.imshow(height_mm, cmap=cmap, origin="lower", extent=(-half, half, -half, half), vmin=vmin,
                   vmax=vmax if vmax > vmin else vmin + 1e-3, interpolation="nearest")
    if colorbar:
        cb = ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.03)
        cb.set_label("height z (mm)", fontsize=fontsize)
        cb.ax.tick_params(labelsize=fontsize - 1)
    if candidates and rec.candidates_m is not None and len(rec.candidates_m):
        rel_mm = (np.asarray(rec.candidates_m, np.float64)[:, :2] - np.asarray(rec.grip_point_m)[:2]) * 1000.0
        inside = np.all(np.abs(rel_mm) <= half, axis=1)
        label = f"{int(inside.sum())} wrinkle candidates"
        if (~inside).any():
            label += f" (+{int((~inside).sum())} outside)"
        # magenta rings with a black outline stay visible on any height colour
        ax.scatter(rel_mm[inside, 0], rel_mm[inside, 1], s=70, facecolors="none", edgecolors="black", linewidths=3)
        ax.scatter(rel_mm[inside, 0], rel_mm[inside, 1], s=70, facecolors="none", edgecolors=CANDIDATE_COLOUR,
                   linewidths=1.8, label=label)
    _draw_gripper(ax, rec, half)
    ax.set_xlim(-half, half)
    ax.set_ylim(-half, half)
    ax.set_xlabel("x from grip point (mm)", fontsize=fontsize)
    ax.set_ylabel("y from grip point (mm)", fontsize=fontsize)
    ax.tick_params(labelsize=fontsize - 1)
    if legend:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), fontsize=fontsize - 1, frameon=False, ncol=1)


def _cmap_with_nan():
    import matplotlib

    return matplotlib.colormaps["viridis"].with_extremes(bad="#9e9e9e")  # grey: unknown depth


def _draw_gripper(ax: Axes, rec: IterationRecord, half_mm: float) -> None:
    yaw = float(rec.gripper_yaw_rad)
    opening_mm = float(np.nanmax(rec.gripper_width_mm)) if len(rec.gripper_width_mm) else float("nan")
    ux, uy = math.cos(yaw), math.sin(yaw)
    reach = 0.6 * half_mm  # the axis is drawn long enough to read its angle at a glance
    opening_text = f"{opening_mm:.1f} mm" if math.isfinite(opening_mm) else "unknown"
    ax.plot([-reach * ux, reach * ux], [-reach * uy, reach * uy], color=GRIP_COLOUR, lw=1.5, ls="--",
            label=f"gripper closing axis, yaw {math.degrees(yaw):.1f}°")
    # the pads at the widest recorded opening, kept apart enough to be seen as two
    r = min(max(opening_mm if math.isfinite(opening_mm) else 0.0, 8.0), 2 * half_mm) / 2
    pad_len, pad_w = min(20.0, half_mm), 3.0
    for sign in (-1, 1):
        cx, cy = sign * r * ux, sign * r * uy
        # a finger pad: long side perpendicular to the closing axis
        pad = Rectangle((cx - pad_w / 2, cy - pad_len / 2), pad_w, pad_len, angle=math.degrees(yaw),
                        rotation_point="center", facecolor=GRIP_COLOUR, edgecolor="black", lw=0.6, alpha=0.9,
                        label=f"finger pads (widest recorded opening {opening_text})" if sign > 0 else None)
        ax.add_patch(pad)
    ax.plot([0], [0], marker="+", color=MAX_CONTACT_COLOUR, ms=14, mew=2.5, ls="none", label="grip point")


def draw_width_force(ax: Axes, rec: IterationRecord, marker_time_s: float | None = None,
                     fontsize: float = 8) -> None:
    """Gripper width (mm, left axis) and grip force (N, right axis) over the closure."""
    t_s = np.asarray(rec.frame_time_s, np.float64)
    ax.plot(t_s, rec.gripper_width_mm, color="#1f77b4", lw=1.6, label="width (mm)")
    ax.set_ylabel("gripper width (mm)", color="#1f77b4", fontsize=fontsize)
    ax.tick_params(axis="y", labelcolor="#1f77b4", labelsize=fontsize - 1)
    ax.tick_params(axis="x", labelsize=fontsize - 1)
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    ax2.plot(t_s, rec.gripper_force_n, color="#2ca02c", lw=1.6, label="force (N)")
    ax2.set_ylabel("grip force (N)", color="#2ca02c", fontsize=fontsize)
    ax2.tick_params(axis="y", labelcolor="#2ca02c", labelsize=fontsize - 1)
    if marker_time_s is not None:
        ax.axvline(marker_time_s, color=MAX_CONTACT_COLOUR, ls=":", lw=1.5)


def draw_contact_share(ax: Axes, rec: IterationRecord, frame_scores: np.ndarray, threshold: float,
                       marker_index: int, shown: list[int], fontsize: float = 8) -> None:
    """The touched share of the sensor per frame (the automatic contact measure) against its threshold."""
    t_s = np.asarray(rec.frame_time_s, np.float64)
    ax.plot(t_s, 100 * frame_scores, color="#9467bd", lw=1.6, label="touched share (%)")
    ax.axhline(100 * threshold, color="gray", ls="--", lw=1, label=f"contact threshold {100 * threshold:.1f} %")
    if shown:
        ax.plot(t_s[shown], 100 * frame_scores[shown], "o", color="black", ms=3, label="frames shown above")
    if 0 <= marker_index < len(t_s):
        ax.axvline(t_s[marker_index], color=MAX_CONTACT_COLOUR, ls=":", lw=1.5,
                   label=f"max contact #{marker_index} ({t_s[marker_index]:.3f} s)")
    ax.set_xlabel("time since closure start (s)", fontsize=fontsize)
    ax.set_ylabel("touched share (%)", fontsize=fontsize)
    ax.tick_params(labelsize=fontsize - 1)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=fontsize - 1, framealpha=0.8)

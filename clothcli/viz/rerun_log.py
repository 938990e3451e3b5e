"""Iterations as rerun recordings (`clothcli show ITER --rerun`): video, scalars, depth and 3-D on one time axis.

Needs the optional extra `clothcli[viz]` (rerun-sdk); `require_rerun` turns its absence into one line.
What is logged (entity paths; timelines `closure_time` in seconds since the closure started, `frame`, and
for a session `iteration` and `session_time`, the iterations one after another):

- `gelsight/frame`: every GelSight frame (raw for one iteration, JPEG for a session: a whole session raw
  would be a gigabyte); `gelsight/background`; `gelsight/change_at_max_contact` (the viz change map);
- `gripper/width_mm`, `gripper/force_n`; `contact/touched_share_pct` per frame (the automatic contact
  measure) and `contact/threshold_pct`;
- `depth/patch`: the depth patch as a depth image in metres, +y up as on the contact sheet, with
  `depth/patch/grip_point`, `depth/patch/closing_axis` and `depth/patch/candidates` in its pixels;
- `world/candidates` (the wrinkle candidates in `D_W`, world metres), `world/grip_point`,
  `world/closing_axis`, `world/depth_patch` (the patch's heights as 3-D points);
- `attributes`: the attributes table of `show`, as Markdown.
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.errors import ClothError
from clothcli.perception.contact import DEFAULT_AREA_THRESHOLD
from clothcli.review.inspect import Inspection, attributes
from clothcli.viz.frames import MAX_CONTACT_RGB, change_percent, change_rgb

APPLICATION_ID = "clothcli"
SESSION_GAP_S = 0.5  # between two iterations on the session_time axis
GRIP_RGB = (255, 127, 14)
CANDIDATE_RGB = (255, 63, 208)


def require_rerun() -> Any:
    try:
        import rerun
    except ImportError:
        raise ClothError("--rerun needs the optional extra: pip install 'clothcli[viz]' (rerun-sdk)") from None
    return rerun


def viewer_can_run() -> bool:
    """A native viewer needs a display and the `rerun` executable (installed with rerun-sdk)."""
    has_display = bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return has_display and shutil.which("rerun") is not None


def new_stream(name: str) -> Any:
    rr = require_rerun()
    return rr.RecordingStream(APPLICATION_ID, recording_id=name)


def log_iterations(stream: Any, inspections: Iterable[Inspection], session: bool = False) -> int:
    """Log each iteration in turn; a session's are laid one after another on `session_time`."""
    offset_s, count = 0.0, 0
    for insp in inspections:
        duration_s = _log_one(stream, insp, offset_s if session else None, compress=session)
        offset_s += duration_s + SESSION_GAP_S
        count += 1
    return count


def _set_time(stream: Any, insp: Inspection, t_s: float, frame: int, offset_s: float | None) -> None:
    stream.set_time("closure_time", duration=float(t_s))
    stream.set_time("frame", sequence=int(frame))
    if offset_s is not None:
        stream.set_time("iteration", sequence=int(insp.rec.iteration_index))
        stream.set_time("session_time", duration=float(offset_s + t_s))


def _log_one(stream: Any, insp: Inspection, offset_s: float | None, compress: bool) -> float:
    import rerun as rr

    rec, analysis = insp.rec, insp.analysis
    t_s = np.asarray(rec.frame_time_s, np.float64)
    t0 = float(t_s[0]) if len(t_s) else 0.0
    _set_time(stream, insp, t0, 0, offset_s)
    stream.log("attributes", rr.TextDocument(_markdown(attributes(insp)), media_type="text/markdown"))
    stream.log("gelsight/background", rr.Image(rec.background_rgb))
    _log_depth(stream, rec)
    threshold_pct = 100.0 * DEFAULT_AREA_THRESHOLD
    scores = np.asarray(analysis.frame_scores, np.float64)
    for i in range(rec.n_frames):
        _set_time(stream, insp, float(t_s[i]), i, offset_s)
        image = rr.Image(rec.frames_rgb[i])
        stream.log("gelsight/frame", image.compress(jpeg_quality=92) if compress else image)
        stream.log("gripper/width_mm", rr.Scalars(float(rec.gripper_width_mm[i])))
        stream.log("gripper/force_n", rr.Scalars(float(rec.gripper_force_n[i])))
        stream.log("contact/touched_share_pct", rr.Scalars(100.0 * float(scores[i])))
        stream.log("contact/threshold_pct", rr.Scalars(threshold_pct))
        if i == analysis.max_contact_index:
            change = change_rgb(change_percent(rec.frames_rgb[i], rec.background_rgb))
            stream.log("gelsight/change_at_max_contact", rr.Image(change))
    return float(t_s[-1] - t0) if len(t_s) else 0.0


def _log_depth(stream: Any, rec: Any) -> None:
    import rerun as rr

    patch_m = np.asarray(rec.depth_patch_m, np.float32)
    size_m = float(rec.depth_patch_size_m)
    pixels = patch_m.shape[0]
    shown = np.nan_to_num(np.flipud(patch_m), nan=0.0)  # rows +y up, as on the sheet; 0 = no reading in rerun
    stream.log("depth/patch", rr.DepthImage(shown, meter=1.0))
    grip = np.asarray(rec.grip_point_m, np.float64)
    yaw = float(rec.gripper_yaw_rad)
    centre = pixels / 2.0
    reach_px = 0.3 * pixels
    ux, uy = math.cos(yaw), -math.sin(yaw)  # image v grows downwards, world y upwards
    stream.log("depth/patch/grip_point", rr.Points2D([[centre, centre]], colors=[MAX_CONTACT_RGB], radii=1.5,
                                                     labels=["grip point"]))
    stream.log("depth/patch/closing_axis", rr.LineStrips2D(
        [[[centre - reach_px * ux, centre - reach_px * uy], [centre + reach_px * ux, centre + reach_px * uy]]],
        colors=[GRIP_RGB], labels=[f"closing axis, yaw {math.degrees(yaw):.1f}°"]))
    candidates = None if rec.candidates_m is None else np.asarray(rec.candidates_m, np.float64).reshape(-1, 3)
    if candidates is not None and len(candidates):
        rel = (candidates[:, :2] - grip[:2]) / size_m  # patch widths from the grip point
        inside = np.all(np.abs(rel) <= 0.5, axis=1)
        uv = np.stack([(rel[inside, 0] + 0.5) * pixels, (0.5 - rel[inside, 1]) * pixels], axis=1)
        stream.log("depth/patch/candidates", rr.Points2D(uv, colors=[CANDIDATE_RGB], radii=1.0))
        stream.log("world/candidates", rr.Points3D(candidates, colors=[CANDIDATE_RGB], radii=0.002,
                                                   labels=[f"candidate {k}" for k in range(len(candidates))]))
    stream.log("world/grip_point", rr.Points3D([grip], colors=[MAX_CONTACT_RGB], radii=0.003))
    half_axis_m = 0.3 * size_m
    stream.log("world/closing_axis", rr.LineStrips3D(
        [[grip - half_axis_m * np.array([math.cos(yaw), math.sin(yaw), 0.0]),
          grip + half_axis_m * np.array([math.cos(yaw), math.sin(yaw), 0.0])]], colors=[GRIP_RGB]))
    cells = (np.arange(pixels) + 0.5) / pixels * size_m - size_m / 2.0
    xx, yy = np.meshgrid(grip[0] + cells, grip[1] + cells)  # row r along +y, as the patch is stored
    known = np.isfinite(patch_m)
    if known.any():
        points = np.stack([xx[known], yy[known], patch_m[known].astype(np.float64)], axis=1)
        stream.log("world/depth_patch", rr.Points3D(points, radii=0.0006))


def _markdown(rows: list[tuple[str, str]]) -> str:
    lines = ["| attribute | value |", "| --- | --- |"]
    lines += [f"| {k} | {v.replace('|', '/')} |" for k, v in rows]
    return "\n".join(lines)


def write_rrd(path: Path, name: str, inspections: Iterable[Inspection], session: bool = False) -> int:
    """Log the iterations into a new .rrd file at `path`; how many were logged."""
    stream = new_stream(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    stream.save(str(path))
    count = log_iterations(stream, inspections, session)
    stream.flush()
    stream.disconnect()
    return count


def spawn_viewer(name: str, inspections: Iterable[Inspection], session: bool = False) -> int:
    """Start the rerun viewer and stream the iterations to it."""
    rr = require_rerun()
    stream = new_stream(name)
    rr.spawn(recording=stream)
    count = log_iterations(stream, inspections, session)
    stream.flush()
    return count

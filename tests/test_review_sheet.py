"""The drawings: frames chosen for the grid, where candidates and the gripper land, odd recordings."""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from factories import make_record
from matplotlib.figure import Figure

from clothcli.perception.contact import judge_contact
from clothcli.viz import draw
from clothcli.viz.preview import render_preview
from clothcli.viz.sheet import render_contact_sheet


@pytest.mark.parametrize("n, count, must", [(30, 18, 29), (30, 18, 4), (5, 18, 2), (100, 8, 57), (1, 8, 0)])
def test_sample_frame_indices_spread_and_hold_the_max_contact_frame(n: int, count: int, must: int) -> None:
    picked = draw.sample_frame_indices(n, count, must)
    assert must in picked
    assert picked == sorted(set(picked)) and len(picked) == min(n, count)
    assert picked[0] in (0, must) and 0 <= min(picked) and max(picked) < n


def test_sample_frame_indices_of_an_empty_video() -> None:
    assert draw.sample_frame_indices(0, 8, -1) == []


def test_candidates_and_gripper_are_drawn_in_mm_relative_to_the_grip_point() -> None:
    rec = make_record()
    rec.grip_point_m = np.array([0.10, 0.20, 0.01])
    rec.gripper_yaw_rad = math.radians(90)  # fingers close along world +y
    rec.candidates_m = np.array([[0.11, 0.18, 0.0], [0.10, 0.20, 0.0], [0.50, 0.50, 0.0]], np.float32)
    ax = Figure().add_subplot()
    draw.draw_depth_patch(ax, rec)
    offsets = ax.collections[-1].get_offsets()
    np.testing.assert_allclose(offsets, [[10.0, -20.0], [0.0, 0.0]], atol=1e-3)  # the far one is left out
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "2 wrinkle candidates (+1 outside)" in labels
    axis_line = next(line for line in ax.get_lines() if "closing axis" in line.get_label())
    xs, ys = axis_line.get_data()
    assert np.allclose(xs, 0.0, atol=1e-9) and abs(ys[1] - ys[0]) > 30.0  # along world y
    pads = [(r.get_x() + r.get_width() / 2, r.get_y() + r.get_height() / 2) for r in ax.patches]
    np.testing.assert_allclose(sorted(pads, key=lambda c: c[1]), [(0.0, -15.0), (0.0, 15.0)], atol=1e-9)  # 30 mm
    assert ax.get_xlim() == (-55.0, 55.0)  # 110 mm patch centred on the grip point


def test_sheet_and_preview_of_an_odd_recording(tmp_path: Path) -> None:
    """No candidates, unknown depth (NaN) over half the patch, no contact at all: still a readable sheet."""
    rec = make_record(contact=False)
    rec.candidates_m = None
    rec.depth_patch_m[:, :32] = np.nan
    verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
    sheet = render_contact_sheet(rec, verdict, "odd", [("a", "b")], tmp_path / "s.png")
    preview = render_preview(rec, verdict, tmp_path / "p.png")
    for path in (sheet, preview):
        assert mpimg.imread(path)[..., :3].std() > 0.05


def test_sheet_of_a_recording_without_frames(tmp_path: Path) -> None:
    rec = make_record(n_frames=0)
    verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
    assert verdict.max_contact_index == -1
    path = render_contact_sheet(rec, verdict, "empty", [], tmp_path / "e.png")
    assert path.stat().st_size > 1000
    assert render_preview(rec, verdict, tmp_path / "p.png").exists()

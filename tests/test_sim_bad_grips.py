"""Grips that make contact yet give poor data, and look it: partial coverage, a seam, a light press, creep, a smudge.

On the landed simulator every grip with contact pressed the whole fold squarely into a clean gel, so low
confidence could only mean an unfamiliar garment (Table III's missing re-trial effect). The cause of each poor
grip is the simulator's ground truth (`x_sim_grip_quality`), stored for reports and never read by training.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from clothcli.cli.app import run
from clothcli.rig.protocols import Pose
from clothcli.sim.garments import generate_garment
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.learnability import held_fold
from clothcli.sim.physics import decide_grip
from clothcli.sim.press import Smudge, build_press
from clothcli.sim.scene import build_scene
from clothcli.sim.sensors import SimSensor, sensor_spec
from clothcli.store.recording import read_iteration

CLOTHCLI = Path(__file__).resolve().parents[1] / "clothcli"


@pytest.fixture(scope="module")
def sensor():
    return SimSensor(sensor_spec(0), OpticalModel(load_calibration(), 160, 120))


def _render(sensor, garment, outcome, force=20.0, smudge=None):
    optics = sensor.optics
    press = build_press(garment, outcome, optics.dome_mm, optics.mm_per_px, np.random.default_rng(5), smudge)
    frame = sensor.render(press.indentation(force), press.shear_dir, press.shear_gain_mm, np.random.default_rng(6))
    return frame.astype(np.float32) - sensor.blank_rgb


def _changed(diff: np.ndarray) -> float:
    return float((np.abs(diff).sum(axis=2) > 30).mean())


def _texture(diff: np.ndarray, where: np.ndarray | None = None) -> float:
    """Fine detail of the change: |Laplacian| of the grey difference, inside the pressed area."""
    grey = diff.mean(axis=2)
    lap = np.abs(cv2.Laplacian(grey, cv2.CV_32F))
    mask = (np.abs(diff).sum(axis=2) > 30) if where is None else where
    return float(lap[mask].mean())


def test_each_cause_of_a_poor_grip_is_drawn_so_that_it_looks_poor(sensor):
    garment = next(g for g in (generate_garment(0, i) for i in range(60)) if g.textile == "denim")
    good = held_fold(garment, np.random.default_rng(2))
    good = dataclasses.replace(good, engagement_mm=11.0, angle_to_fold_rad=0.0)
    base = _render(sensor, garment, good)
    partial = _render(sensor, garment, dataclasses.replace(good, coverage_mm=(-9.0, -1.0)))
    seam = _render(sensor, garment, dataclasses.replace(good, seam=(2.0, 0.0, 2.0 * garment.thickness_mm)))
    light = _render(sensor, garment, good, force=20.0 * 0.25)
    optics = sensor.optics
    still, sliding = (build_press(garment, o, optics.dome_mm, optics.mm_per_px, np.random.default_rng(5))
                      for o in (good, dataclasses.replace(good, creep_mm=1.2)))
    smudge = Smudge((0.6, 0.5), 3.0, 0.12)
    smudged = _render(sensor, garment, good, smudge=smudge)
    assert _changed(partial) < 0.7 * _changed(base)  # bare gel where the cloth ends
    assert _changed(seam) < 0.7 * _changed(base)  # the ridge holds the gel off the rest
    assert np.abs(light).mean() < 0.6 * np.abs(base).mean()  # a faint press
    def relief_detail(press) -> float:
        return float(np.abs(cv2.Laplacian(press.relief_mm, cv2.CV_32F)).mean())

    assert relief_detail(sliding) < 0.6 * relief_detail(still)  # the relief smeared along the slide
    assert sliding.shear_gain_mm > 2 * still.shear_gain_mm  # and the markers dragged with it
    h, w = base.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]
    blob = np.hypot(yy - 0.6 * h, xx - 0.5 * w) < 0.6 * 3.0 / sensor.optics.mm_per_px
    clean, dirty = (build_press(garment, good, optics.dome_mm, optics.mm_per_px, np.random.default_rng(5), sm)
                    for sm in (None, smudge))
    lap = [np.abs(cv2.Laplacian(p.relief_mm, cv2.CV_32F))[blob].mean() for p in (clean, dirty)]
    assert lap[1] < 0.3 * lap[0]  # the deposit fills the fabric's relief under it
    assert _texture(smudged, blob) < 0.9 * _texture(base, blob)  # and the frame shows less of it there


def test_a_realistic_share_of_grips_with_contact_is_poor_and_every_cause_occurs():
    """Grips across random folds of many garments, decided by the physics alone (no rendering)."""
    qualities = []
    for gid in range(30):
        garment = generate_garment(0, gid)
        rng = np.random.default_rng(gid)
        for it in range(4):
            scene = build_scene(garment, np.random.default_rng([gid, it]))
            fold = scene.folds[it % len(scene.folds)]
            along = rng.uniform(-0.35, 0.35) * fold.length_m  # wrinkle candidates lie along the crest
            x = fold.centre_m[0] + along * math.cos(fold.direction_rad)
            y = fold.centre_m[1] + along * math.sin(fold.direction_rad)
            yaw = fold.direction_rad + math.pi / 2 + rng.normal(0.0, 0.15)  # across the wrinkle, roughly
            top = float(scene.height_at(x, y))
            outcome = decide_grip(scene, Pose(x, y, max(top - 0.012, 0.004), yaw), 60.0, 20.0, rng)
            if outcome.kind != "miss":
                qualities.append(outcome.quality)
    poor = [q for q in qualities if q != "good"]
    assert len(qualities) > 40
    # no paper figure gives the share; between one in ten and a half is what a person marking "contact not
    # good" by hand would plausibly find (the README gives the benchmark's own share)
    assert 0.1 <= len(poor) / len(qualities) <= 0.5, (len(poor), len(qualities))
    for cause in ("partial", "seam", "light", "creep"):
        assert any(cause in q for q in poor), cause


def test_the_cause_is_stored_with_each_iteration_and_nothing_that_learns_reads_it(tmp_path):
    data = tmp_path / "data"
    assert run(["--data", str(data), "sim", "dataset", "--garments", "1", "--iterations", "4", "--tactile-size",
                "80x60", "--seed", "3", "--jobs", "1"]) == 0
    records = [read_iteration(p, frames=False) for p in sorted(data.glob("recordings/*/*/*.h5"))]
    assert len(records) == 4
    for rec in records:
        assert isinstance(rec.attrs["sim_smudge"], (bool, np.bool_))
        if rec.attrs.get("sim_grip") in ("hold", "slip"):
            assert rec.attrs["sim_grip_quality"].split("+")[0] in ("good", "partial", "seam", "light", "creep",
                                                                   "smudge")
    learners = [*CLOTHCLI.glob("learn/*.py"), CLOTHCLI / "explore" / "decision.py", CLOTHCLI / "explore" / "policy.py"]
    for path in learners:
        assert "sim_" not in path.read_text().replace("sim_truth", ""), path

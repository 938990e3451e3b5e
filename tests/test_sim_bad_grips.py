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
import yaml

from clothcli.cli.app import run
from clothcli.rig.protocols import Pose
from clothcli.sim.garments import generate_garment
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.learnability import held_fold
from clothcli.sim.physics import decide_grip
from clothcli.sim.press import SMUDGE_HIDES_SHARE, Smudge, build_press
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


def test_a_deposit_on_the_gel_shows_in_every_frame_and_dulls_the_imprint_under_it(sensor):
    """Dirt sits on the coating, so the camera sees the gel through it in the background too: subtracting the
    background leaves the press's change under it dulled by the light it takes (a smudge looks poor)."""
    garment = next(g for g in (generate_garment(0, i) for i in range(60)) if g.textile == "denim")
    good = dataclasses.replace(held_fold(garment, np.random.default_rng(2)), engagement_mm=11.0, angle_to_fold_rad=0.0)
    optics = sensor.optics
    shape = (optics.height, optics.width)
    smudge = Smudge((0.6, 0.5), 3.0, 0.0, opacity=0.6)  # no thickness: the dulling alone
    reflectance = smudge.reflectance(shape, optics.mm_per_px)
    under = smudge.cover(shape, optics.mm_per_px) > 0.9
    clear = ~(smudge.cover(shape, optics.mm_per_px) > 0.01)
    press = build_press(garment, good, optics.dome_mm, optics.mm_per_px, np.random.default_rng(5), smudge)
    frames = [sensor.render(press.indentation(20.0), press.shear_dir, press.shear_gain_mm, np.random.default_rng(6),
                            r) for r in (None, reflectance)]
    blanks = [sensor.blank(np.random.default_rng(7), r).astype(np.float32) for r in (None, reflectance)]
    assert blanks[1][under].mean() < 0.5 * blanks[0][under].mean()  # a dark spot on the raw gel, before any touch
    assert abs(blanks[1][clear].mean() - blanks[0][clear].mean()) < 1.0  # and nothing elsewhere
    clean, dirty = (f.astype(np.float32) - b for f, b in zip(frames, blanks, strict=True))
    assert np.abs(dirty[under]).mean() < 0.55 * np.abs(clean[under]).mean()  # the imprint dulled under it
    assert abs(np.abs(dirty[clear]).mean() - np.abs(clean[clear]).mean()) < 0.5  # and as it was elsewhere


def test_a_smudge_makes_a_grip_poor_where_it_hides_a_share_of_the_contact(tmp_path):
    """A deposit off the cloth harms nothing: the grip is poor by the smudge only where it covers at least
    SMUDGE_HIDES_SHARE of the pressed area (the share of bare pad that makes a grip partial)."""
    contact = np.zeros((60, 80), bool)
    contact[30:, :] = True
    over, aside = Smudge((0.75, 0.5), 3.0, 0.1, 0.5), Smudge((0.1, 0.1), 0.5, 0.1, 0.5)
    assert over.hidden_share(contact, 0.236) > SMUDGE_HIDES_SHARE > aside.hidden_share(contact, 0.236) == 0.0
    rig = yaml.safe_load((CLOTHCLI.parent / "hardware" / "sim.yaml").read_text())
    rig["sim"]["gel_smudge_probability"] = 1.0
    (tmp_path / "rig.yaml").write_text(yaml.safe_dump(rig))
    data = tmp_path / "data"
    assert run(["--data", str(data), "sim", "dataset", "--garments", "2", "--iterations", "8", "--tactile-size",
                "80x60", "--seed", "1", "--jobs", "1", "--rig", str(tmp_path / "rig.yaml")]) == 0
    contact_attrs = [a for a in (read_iteration(p, frames=False).attrs for p in data.glob("recordings/*/*/*.h5"))
                     if a.get("sim_grip") in ("hold", "slip")]
    assert len(contact_attrs) >= 5
    hides = [a["sim_smudge_hidden_share"] >= SMUDGE_HIDES_SHARE for a in contact_attrs]
    assert [("smudge" in a["sim_grip_quality"]) for a in contact_attrs] == hides
    assert any(hides)

"""The contact onset that starts a recording, against the simulator's noisy force readings (sim/readout.py).

The paper's rig records 10 to 25 GelSight frames per gripping iteration, from contact to the stop. A
gripper's force reading has an offset after the tare and ripple, so a fixed threshold just above zero
fires during the free travel and the record starts frames before the cloth is met.
"""

import numpy as np
import pytest

from clothcli.cli.app import run
from clothcli.collect.onset import ContactOnset
from clothcli.collect.procedure import PerceptionSettings
from clothcli.sim.readout import READOUT_DEFAULTS, GraspReadout, session_gain
from clothcli.store.catalog import Catalog

PAPER_FRAMES = (10, 25)  # "Typically the GelSight records 10 to 25 frames for one gripping iteration" (Sec. III)


def _free_travel_onsets(model: str, grasps: int = 500) -> int:
    """Grasps whose free travel alone (3 to 30 readings of zero true force) is judged contact."""
    spec, false = READOUT_DEFAULTS[model], 0
    for seed in range(grasps):
        rng = np.random.default_rng([seed, 7])
        readout = GraspReadout.draw(spec, session_gain(spec, rng), rng)
        onset = ContactOnset(PerceptionSettings().contact_force_n, PerceptionSettings().contact_confirm_readings)
        false += any(onset.update(readout.force_n(0.0)) for _ in range(int(rng.integers(3, 31))))
    return false


@pytest.mark.parametrize("model", ["wsg50", "robotiq"])
def test_the_free_travel_noise_is_not_contact(model):
    assert _free_travel_onsets(model) <= 0.05 * 500  # a false onset only on a short free travel


def test_a_rising_force_is_contact_within_the_confirmation():
    onset = ContactOnset(0.2, confirm=2)
    readings = [0.0] * 5 + [0.1, 0.35, 0.6, 1.0]
    verdicts = [onset.update(f) for f in readings]
    assert verdicts == [False] * 7 + [True, True]  # 0.35 is the first above the bar (0.1 + 0.2), 0.6 confirms it


def test_a_spike_that_falls_back_is_noise_and_raises_the_bar():
    onset = ContactOnset(0.2, confirm=2)
    assert not any(onset.update(f) for f in [0.0, 0.0, 0.0, 4.0, 0.0])  # a quantised reading's one step
    assert onset.bar_n() == pytest.approx(4.2)
    assert onset.update(9.0, blocked=False) is False and onset.update(9.0) is True
    assert ContactOnset(0.2).update(0.0, blocked=True)  # a blocked gripper is holding something


def test_a_simulated_session_records_the_papers_frame_count(tmp_path):
    """The default sim rig (WSG 50 readout noise on): its contact iterations typically keep 10-25 frames."""
    root = tmp_path / "d"
    assert run(["--data", str(root), "sim", "dataset", "--garments", "4", "--iterations", "6", "--seed", "3",
                "--tactile-size", "160x120", "--jobs", "1"]) == 0
    with Catalog.open(root) as catalog:
        frames = [r.n_frames for r in catalog.iterations() if r.outcome == "contact"]
    assert len(frames) >= 8
    typical = np.mean([PAPER_FRAMES[0] <= n <= PAPER_FRAMES[1] for n in frames])
    assert typical >= 0.75, sorted(frames)  # "typically": three in four at least (a fixed 0.2 N onset: 9 of 16)

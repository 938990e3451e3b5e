"""bench/table3_intervals.py: Table III's raises with intervals over garments, and AUROC per poor-grip cause."""

from __future__ import annotations

import json

import numpy as np
import pytest
from bench_scripts import load_bench


@pytest.fixture(scope="module")
def intervals():
    return load_bench("table3_intervals")


def _exploration(garment: int, first: bool, retrial: bool, trials=(), contacts=None) -> dict:
    return {"garment_id": garment, "correct": {"first": {"thickness": first}, "retrial": {"thickness": retrial},
                                               "fused": {"thickness": first}},
            "contact_trials": [list(t) for t in trials],
            "contacts": [True] * len(trials) if contacts is None else contacts}


def test_the_interval_draws_garments_not_explorations(intervals):
    # two garments, fifty explorations each: re-trial fixes every exploration of one and none of the other.
    # Over explorations the raise would look sure (about 0.40 to 0.60); over garments it is 0, 0.5 or 1.
    log = [_exploration(g, False, g == 1) for g in (1, 2) for _ in range(50)]
    point, low, high = intervals.raise_interval(log, "retrial", 2000, np.random.default_rng(0))
    assert point == pytest.approx(0.5)
    assert low == 0.0 and high == 1.0
    fused = intervals.raise_interval(log, "fused", 200, np.random.default_rng(0))
    assert fused == (0.0, 0.0, 0.0)


def test_auroc_per_cause_ranks_good_grips_against_each_cause(intervals):
    trials = [(0.9, 0.5, "good"), (0.8, 0.5, "good"), (0.1, 0.5, "seam"), (0.95, 0.5, "smudge"),
              (0.5, 0.5, "seam+smudge"), (0.99, 0.5, "")]  # '' is a miss: not graded
    by_cause = intervals.auroc_by_cause([_exploration(1, True, True, trials)])
    assert by_cause["seam"] == (1.0, 2)  # both seam trials below both good ones
    assert by_cause["smudge"] == (0.5, 2)  # one above both good grips, one below
    assert set(by_cause) == {"seam", "smudge"}


def test_what_re_trial_has_to_work_with(intervals):
    log = [_exploration(1, False, True, [(0.2, 0.1, "creep"), (0.9, 0.5, "good")]),  # poor first grip, wrong
           _exploration(2, True, True, [(0.8, 0.5, "good")]),  # good first grip, right
           _exploration(3, False, False, [(0.7, 0.5, "good")], contacts=[False, True])]  # a miss, then contact
    first = intervals.first_trials(log, 0.75)
    assert first["trials_with_contact"] == pytest.approx(4 / 5) and first["first_missed"] == pytest.approx(1 / 3)
    assert first["first_poor_of_contact"] == 0.5
    assert first["first_right_after_contact"] == 0.5 and first["first_right_after_miss"] == 0.0
    assert first["passes_good"] == pytest.approx(2 / 3) and first["passes_poor"] == 0.0


def test_it_prints_the_figures_of_an_explore_file(intervals, tmp_path, capsys):
    log = [_exploration(g, g % 2 == 0, True, [(0.9, 0.4, "good"), (0.2, 0.3, "creep")]) for g in range(6)]
    path = tmp_path / "table3.json"
    path.write_text(json.dumps({"explorations_log": log}))
    assert intervals.main([str(path), "--resamples", "100"]) == 0
    out = capsys.readouterr().out
    assert "6 explorations of 6 garments; first trial 0.500" in out
    assert "re-trial minus first: +0.500" in out and "AUROC good against creep (6 trials): 1.00" in out


@pytest.mark.parametrize("text", ["not json", json.dumps({"no": "log"}), json.dumps({"explorations_log": []})])
def test_a_file_that_is_not_a_table_three_gets_one_line(intervals, tmp_path, capsys, text):
    path = tmp_path / "bad.json"
    path.write_text(text)
    assert intervals.main([str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err

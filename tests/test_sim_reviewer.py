"""The simulated reviewer: the paper's person who marked poor-contact iterations invalid (Sec. IV-C).

Without it, tactile networks trained on poor grips too (they pass the automatic contact verdict) and the
depth network learned them as successes, unlike the paper's protocol. Its verdicts carry their own source
and author, never override anyone's review, and err at the stated rates.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from bench_scripts import load_bench

from clothcli.cli.app import run
from clothcli.learn.datasets import collect_samples
from clothcli.schema import load_schema
from clothcli.sim import reviewer
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration

ROOT = Path(__file__).resolve().parents[1]


def test_judge_is_a_person_with_a_miss_and_a_false_alarm_rate():
    assert reviewer.judge(False, "", 0.99)[0] == "invalid"
    assert reviewer.judge(True, "good", 0.5)[0] == "valid"
    assert reviewer.judge(True, "good", reviewer.FALSE_ALARM_RATE / 2)[0] == "invalid"
    assert reviewer.judge(True, "partial+smudge", 0.5) == ("invalid", "poor contact: partial, smudge")
    assert reviewer.judge(True, "creep", reviewer.MISS_RATE / 2)[0] == "valid"
    with pytest.raises(Exception, match="simulated recordings only"):
        reviewer.judge(True, None, 0.5)
    # over many recordings the draws give the stated rates
    draws = [reviewer._draw(0, f"recordings/g{i}.h5") for i in range(4000)]
    missed = sum(reviewer.judge(True, "seam", u)[0] == "valid" for u in draws) / len(draws)
    flagged = sum(reviewer.judge(True, "good", u)[0] == "invalid" for u in draws) / len(draws)
    assert abs(missed - reviewer.MISS_RATE) < 0.02 and abs(flagged - reviewer.FALSE_ALARM_RATE) < 0.015


def _simulated_store(base: Path) -> Path:
    rig = yaml.safe_load((ROOT / "hardware" / "sim.yaml").read_text())
    rig["sim"]["gel_smudge_probability"] = 0.5  # so that a short run surely holds poor grips as well as good ones
    (base / "rig.yaml").write_text(yaml.safe_dump(rig))
    data = base / "data"
    assert run(["--data", str(data), "sim", "dataset", "--garments", "2", "--iterations", "10", "--tactile-size",
                "80x60", "--seed", "4", "--jobs", "1", "--rig", str(base / "rig.yaml")]) == 0
    return data


@pytest.fixture(scope="module")
def store(tmp_path_factory) -> Path:
    return _simulated_store(tmp_path_factory.mktemp("simreview"))


def _copy(store: Path, tmp_path: Path) -> Path:
    """The fixture's recordings (linked) with a catalog of its own, for a test that records reviews."""
    data = tmp_path / "copy"
    data.mkdir()
    (data / "recordings").symlink_to(store / "recordings")
    (data / "catalog.sqlite").write_bytes((store / "catalog.sqlite").read_bytes())
    return data


def _truth(data: Path, row) -> str:
    return read_iteration(data / row.path, frames=False).attrs.get("sim_grip_quality", "")


def test_sim_review_marks_poor_grips_invalid_under_its_own_name_and_training_follows(store, tmp_path):
    data = _copy(store, tmp_path)
    with Catalog.open(data) as catalog:
        rows = catalog.iterations()
        person = next(r for r in rows if r.contact)
        catalog.add_review(person.id, "valid", source="person", author="ada")
    # no errors: every poor grip invalid, every good one valid, the person's verdict kept
    assert run(["--data", str(data), "sim", "review", "--miss-rate", "0", "--false-alarm-rate", "0"]) == 0
    schema = load_schema()
    with Catalog.open(data) as catalog:
        rows = catalog.iterations()
        for row in rows:
            history = catalog.review_history(row.id)
            assert len(history) == 1
            if row.id == person.id:
                assert (history[0]["source"], history[0]["author"]) == ("person", "ada")
                continue
            assert (history[0]["source"], history[0]["author"]) == (reviewer.SOURCE_SIM, reviewer.AUTHOR)
            good = row.contact and _truth(data, row) == "good"
            assert row.effective_valid == good, (row.path, row.contact, _truth(data, row))
        poor = [r for r in rows if r.contact and r.id != person.id and _truth(data, r) != "good"]
        assert poor, "the fixture should hold a poor grip"
        trained_on = {s.path for s in collect_samples(catalog, schema, "tactile")}
        assert not trained_on & {r.path for r in poor}
        depth_targets = {s.path: s.targets[0] for s in collect_samples(catalog, schema, "depth")}
        assert all(depth_targets[r.path] == 0 for r in poor)  # the paper: poor contact is a failed grip
    # a second run finds nothing left to review
    assert run(["--data", str(data), "sim", "review"]) == 0
    with Catalog.open(data) as catalog:
        assert all(len(catalog.review_history(r.id)) == 1 for r in catalog.iterations())


def _verdicts(data: Path) -> dict[tuple[int, int], str]:
    with Catalog.open(data) as catalog:
        return {(r.garment_id, r.iteration_index): r.review_verdict for r in catalog.iterations()}


def test_the_same_commands_give_the_same_review_in_another_store(store, tmp_path):
    """The README's benchmark is `sim dataset` then `sim review`: a user who runs them gets the README's store
    only if the reviewer's errors fall on the same recordings. A recording's folder names the time it was
    collected, so the draws must follow what was collected (garment, session seed, iteration), not the path."""
    again = _simulated_store(tmp_path)  # the same command into another folder, at another time
    first = _copy(store, tmp_path)
    with Catalog.open(first) as a, Catalog.open(again) as b:
        assert {r.path for r in a.iterations()}.isdisjoint(r.path for r in b.iterations())
    rates = ["--miss-rate", "0.5", "--false-alarm-rate", "0.5"]  # every contact is a coin toss: 2^-n by luck
    for data in (first, again):
        assert run(["--data", str(data), "sim", "review", *rates]) == 0
    verdicts = _verdicts(first)
    with Catalog.open(first) as catalog:
        assert sum(r.contact for r in catalog.iterations()) >= 7  # so a path-keyed draw passes by luck < 1 %
    assert verdicts == _verdicts(again) and len(verdicts) == 20
    assert {"valid", "invalid"} <= set(verdicts.values())
    # another reviewer seed is another person: other errors
    (tmp_path / "other").mkdir()
    other = _copy(store, tmp_path / "other")
    assert run(["--data", str(other), "sim", "review", "--seed", "1", *rates]) == 0
    assert _verdicts(other) != verdicts


def test_sim_review_keeps_a_review_made_after_the_rows_were_read(store, tmp_path):
    data = _copy(store, tmp_path)
    with Catalog.open(data) as catalog:
        rows = catalog.iterations()  # read before a person's review lands
        first, second = rows[0], rows[1]
        catalog.add_review(first.id, "invalid", source="person", author="ada")
        catalog.add_review(second.id, "valid", source="person", author="ada")
        catalog.add_reviews([(second.id, "withdrawn", "person", "ada", "")])  # undone: unreviewed again
        tally = reviewer.review_store(catalog, rows, 0, 0.0, 0.0)
        assert first.id not in tally.verdicts and tally.counts["reviewed meanwhile (kept)"] == 1
        assert [h["author"] for h in catalog.review_history(first.id)] == ["ada"]
        assert second.id in tally.verdicts and catalog.review_history(second.id)[-1]["author"] == reviewer.AUTHOR


@pytest.mark.parametrize("args", [["--miss-rate", "1.5"], ["--false-alarm-rate", "-0.1"], ["--seed", "-1"]])
def test_sim_review_refuses_bad_rates_in_one_line(store, args, capsys):
    assert run(["--data", str(store), "sim", "review", *args]) != 0
    err = capsys.readouterr().err.strip()
    assert err and "Traceback" not in err and len(err.splitlines()) == 1


def test_sim_review_dry_run_records_nothing(store):
    assert run(["--data", str(store), "sim", "review", "--dry-run"]) == 0
    with Catalog.open(store) as catalog:
        assert all(r.review_verdict is None for r in catalog.iterations())


def test_sim_review_refuses_an_empty_store(tmp_path, capsys):
    assert run(["--data", str(tmp_path / "none"), "sim", "review"]) != 0


def test_a_poor_touch_discounts_the_confidence_and_its_vote():
    import numpy as np

    from clothcli.explore.decision import TrialView, confidence, fuse
    from clothcli.learn.calibration import given_good_grip
    from clothcli.learn.options import GRIP_HEAD

    sure = {"washing_method": np.array([0.9, 0.05, 0.05])}
    assert confidence(sure) == pytest.approx(0.9)  # a model without the head: the paper's confidence
    poor = {**sure, GRIP_HEAD: np.array([0.8, 0.2])}
    # P(right) = P(good) p + P(poor) / C
    assert confidence(poor) == pytest.approx(0.2 * 0.9 + 0.8 / 3)
    assert confidence({**sure, GRIP_HEAD: np.array([0.0, 1.0])}) == pytest.approx(0.9)
    assert GRIP_HEAD not in given_good_grip(poor, GRIP_HEAD)
    other = {"washing_method": np.array([0.1, 0.8, 0.1]), GRIP_HEAD: np.array([0.05, 0.95])}
    fused = fuse([TrialView(True, poor), TrialView(True, other)], 0.75)
    assert int(np.argmax(fused.probs["washing_method"])) == 1 and GRIP_HEAD not in fused.probs


def test_training_after_the_review_learns_grip_quality_from_the_poor_grips_only(store, tmp_path):
    from clothcli.learn.datasets import MISSING
    from clothcli.learn.infer import load_model, predict_iteration
    from clothcli.learn.options import GRIP_HEAD
    from clothcli.learn.splits import Split
    from clothcli.learn.train import TrainConfig, train

    data = _copy(store, tmp_path)
    assert run(["--data", str(data), "sim", "review", "--miss-rate", "0", "--false-alarm-rate", "0"]) == 0
    schema = load_schema()
    with Catalog.open(data) as catalog:
        poor = {r.path for r in catalog.iterations() if r.contact and not r.effective_valid}
        good = {r.path for r in catalog.iterations() if r.effective_valid}
        missed = {r.path for r in catalog.iterations() if not r.contact and r.n_frames > 0}
        samples = collect_samples(catalog, schema, "tactile", grip_head=True)
    n_props = len(schema.properties)
    assert poor and {s.path for s in samples} == poor | good
    for s in samples:  # a poor grip teaches grip quality only; a valid one the properties too
        assert s.targets[-1] == int(s.path not in poor) and len(s.targets) == n_props + 1
        assert (s.targets[:-1] == (MISSING,) * n_props) == (s.path in poor)
    result = train(data, tmp_path / "m", TrainConfig(network="tactile", epochs=1, batch=4, threads=1))
    split = Split.from_dict(json.loads((tmp_path / "m" / "split.json").read_text()))
    roles = {s.path: split.role(s.garment_id, s.path) for s in samples}
    assert result.counts["train"] == sum(role == "train" for role in roles.values())  # poor ones train ...
    assert result.counts["val"] == sum(role == "val" for role in roles.values())  # poor ones calibrate the head
    assert result.counts["test"] == sum(role == "test" for role in roles.values())
    assert any(roles[p] == "train" for p in poor)
    model = load_model(tmp_path / "m")
    assert GRIP_HEAD in model.keys
    prediction = predict_iteration(model, data / sorted(poor)[0])
    assert 0.0 <= prediction.grip_quality <= 1.0 and GRIP_HEAD in prediction.probabilities()
    assert [p.key for p in prediction.properties] == schema.keys()
    bench = load_bench("grip_confidence")
    measured = bench.measure(data, tmp_path / "m" / "model.pt", "all")
    assert measured["contact_iterations"] == len(poor | good) and measured["poor"] == len(poor)
    assert 0.0 <= measured["auroc"] <= 1.0 and measured["auroc_p_good"] is not None
    # what a poor grip costs: every iteration predicted, counted under its kind (and a poor one under its causes)
    by_grip = measured["accuracy_by_grip"]
    assert by_grip["good"][1] == len(good) and by_grip["poor"][1] == len(poor)
    assert by_grip.get("no contact", (0.0, 0))[1] == len(missed)
    assert all(0.0 <= share <= 1.0 for share, _ in by_grip.values())
    causes = set(by_grip) - {"good", "poor", "no contact"}
    assert causes and all(by_grip[c][1] <= len(poor) for c in causes)

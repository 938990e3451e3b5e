"""What an exploration concludes from its trials (pure functions on hand-made probability arrays), and the
paired policy comparison's bookkeeping."""

from __future__ import annotations

import numpy as np
import pytest

from clothcli.explore.compare import Comparison, sign_test_p
from clothcli.explore.decision import (
    GOOD_DATA,
    TrialView,
    confidence,
    first_trial,
    fuse,
    is_confident,
    last_confident,
    normalised_product,
)
from clothcli.learn.options import GRIP_HEAD


def trial(contact: bool, washing: list[float] | None, thickness: list[float] | None = None) -> TrialView:
    if washing is None:
        return TrialView(contact, None)
    return TrialView(contact, {"washing_method": np.array(washing), "thickness": np.array(thickness or [0.5, 0.5])})


def test_only_a_trial_with_contact_can_be_confident():
    assert is_confident(trial(True, [0.8, 0.2]), 0.75)
    assert not is_confident(trial(False, [0.99, 0.01]), 0.75)  # a miss's blank frames
    assert not is_confident(trial(True, [0.7, 0.3]), 0.75)
    assert is_confident(trial(True, [0.75, 0.25]), 0.75)  # the paper: "below 0.75" re-tries
    assert not is_confident(trial(True, None), 0.0)


def test_last_confident_keeps_the_confident_trial():
    trials = [trial(False, [0.9, 0.1]), trial(True, [0.6, 0.4]), trial(True, [0.2, 0.8], [0.1, 0.9])]
    d = last_confident(trials, 0.75)
    assert (d.method, d.decided_by, d.confident) == ("confident", 2, True)
    assert d.probs["thickness"].tolist() == [0.1, 0.9]
    two = last_confident([trial(True, [0.8, 0.2]), trial(True, [0.1, 0.9])], 0.75)
    assert two.decided_by == 1  # the last confident one


def test_no_confident_trial_falls_back_to_the_most_confident_contact_trial():
    trials = [trial(True, [0.6, 0.4]), trial(False, [0.99, 0.01]), trial(True, [0.35, 0.65]), trial(True, [0.7, 0.3])]
    d = last_confident(trials, 0.75)
    assert (d.method, d.decided_by, d.confident) == ("fallback", 3, False)
    tie = last_confident([trial(True, [0.6, 0.4]), trial(True, [0.4, 0.6])], 0.75)
    assert tie.decided_by == 0  # equal confidence: the earliest
    misses = last_confident([trial(False, [0.6, 0.4]), trial(False, [0.9, 0.1])], 0.75)
    assert misses.decided_by == 1  # no contact at all: the most confident of what there is
    nothing = last_confident([trial(False, None)], 0.75)
    assert (nothing.method, nothing.probs, nothing.decided_by) == ("none", None, None)


def test_fuse_is_the_normalised_product_of_the_contact_trials():
    trials = [trial(True, [0.6, 0.4], [0.2, 0.8]), trial(False, [0.01, 0.99]), trial(True, [0.6, 0.4], [0.5, 0.5])]
    d = fuse(trials, 0.75)
    assert d.method == "fused" and d.decided_by is None
    assert d.probs["washing_method"] == pytest.approx([0.36 / 0.52, 0.16 / 0.52])  # the miss is left out
    assert d.probs["thickness"] == pytest.approx([0.2, 0.8])
    assert d.confident is False  # 0.69 < 0.75
    assert fuse(trials, 0.6).confident is True


def test_fuse_can_disagree_with_the_last_confident_trial():
    """Two fairly sure trials for class 0 outweigh one barely confident trial for class 1."""
    trials = [trial(True, [0.7, 0.3]), trial(True, [0.7, 0.3]), trial(True, [0.24, 0.76])]
    assert int(np.argmax(last_confident(trials, 0.75).probs["washing_method"])) == 1
    assert int(np.argmax(fuse(trials, 0.75).probs["washing_method"])) == 0


def test_fuse_without_contact_uses_every_prediction_and_without_any_gives_none():
    d = fuse([trial(False, [0.6, 0.4]), trial(False, [0.6, 0.4])], 0.75)
    assert d.probs["washing_method"] == pytest.approx([0.36 / 0.52, 0.16 / 0.52])
    assert fuse([trial(True, None)], 0.75).method == "none"


def test_normalised_product_survives_tiny_probabilities():
    p = normalised_product([np.array([1e-300, 1.0])] * 5)
    assert np.isfinite(p).all() and p.sum() == pytest.approx(1.0) and p[1] == pytest.approx(1.0)


def test_first_trial_is_taken_whatever_its_quality():
    d = first_trial([trial(False, [0.4, 0.6]), trial(True, [0.9, 0.1])], 0.75)
    assert (d.decided_by, d.confident) == (0, False) and d.probs["washing_method"].tolist() == [0.4, 0.6]
    assert first_trial([trial(False, None), trial(True, [0.9, 0.1])], 0.75).probs is None
    assert first_trial([], 0.75).method == "none"


def test_sign_test_p_values():
    assert sign_test_p(0, 0) == 1.0
    assert sign_test_p(5, 0) == pytest.approx(2 / 32)
    assert sign_test_p(0, 5) == pytest.approx(2 / 32)
    assert sign_test_p(3, 3) == 1.0
    assert sign_test_p(10, 2) == pytest.approx(2 * (1 + 12 + 66) / 4096)


def test_comparison_pairs_trials_by_index():
    c = Comparison("depth_net", "random")
    c.add([(True, "contact"), (True, "slipped"), (False, "no_contact"), (False, "fault")],
          [(True, "contact"), (False, "no_contact"), (True, "contact"), (False, "no_contact")])
    assert c.grips == 4 and c.contacts == {"policy": 2, "baseline": 2}
    assert c.held == {"policy": 1, "baseline": 2}
    assert c.pairs == {"both": 1, "policy_only": 1, "baseline_only": 1, "neither": 1}
    assert c.rate("policy") == 0.5 and c.rate("baseline", held=True) == 0.5
    assert "sign test p = 1.000" in c.summary_line()


def judged(contact: bool, washing: list[float], p_good: float) -> TrialView:
    return TrialView(contact, {"washing_method": np.array(washing), GRIP_HEAD: np.array([1 - p_good, p_good])})


def test_the_good_data_rule_stops_on_p_good_whatever_the_washing_method_says():
    sure_but_poor = judged(True, [0.99, 0.01], 0.4)
    unsure_but_good = judged(True, [0.55, 0.45], 0.9)
    assert confidence(unsure_but_good.probs, GOOD_DATA) == pytest.approx(0.9)
    assert is_confident(unsure_but_good, 0.75, GOOD_DATA) and not is_confident(sure_but_poor, 0.75, GOOD_DATA)
    assert not is_confident(judged(False, [0.5, 0.5], 0.99), 0.75, GOOD_DATA)  # a miss is never confident
    assert not is_confident(TrialView(True, {"washing_method": np.array([0.99, 0.01])}), 0.01, GOOD_DATA)
    d = last_confident([sure_but_poor, unsure_but_good, sure_but_poor], 0.75, GOOD_DATA)
    assert d.method == "confident" and d.decided_by == 1
    fallback = last_confident([judged(True, [0.9, 0.1], 0.5), judged(True, [0.6, 0.4], 0.7)], 0.75, GOOD_DATA)
    assert fallback.method == "fallback" and fallback.decided_by == 1  # the likeliest good data
    assert fuse([sure_but_poor, unsure_but_good], 0.75, GOOD_DATA).confident is True
    assert fuse([sure_but_poor, sure_but_poor], 0.75, GOOD_DATA).confident is False
    assert first_trial([unsure_but_good], 0.75, GOOD_DATA).confident is True


def test_the_default_stop_rule_is_good_data_only_where_the_model_has_a_grip_judge():
    """A head trained without reviewed poor grips says "good" everywhere: only a fitted judge makes P(good data) a
    stop rule by default. (LoadedModel without a network: the rule reads only the heads and the judge.)"""
    from clothcli.errors import ModelError
    from clothcli.explore.loop import ExploreSettings
    from clothcli.learn.infer import LoadedModel

    def model(keys, judge):
        return LoadedModel(None, "tactile", "compact", (64, 80), keys, None, "m.pt", {}, judge)

    judged, head_only, paper = (model(["washing_method", GRIP_HEAD], {"stats": []}),
                                model(["washing_method", GRIP_HEAD], None), model(["washing_method"], None))
    assert ExploreSettings().for_model(judged).stop_on == GOOD_DATA
    assert ExploreSettings().for_model(head_only).stop_on == "washing"
    assert ExploreSettings().for_model(paper).stop_on == "washing"
    assert ExploreSettings(stop_on="washing").for_model(judged).stop_on == "washing"
    assert ExploreSettings(stop_on=GOOD_DATA).for_model(head_only).stop_on == GOOD_DATA
    with pytest.raises(ModelError, match="no grip-quality head"):
        ExploreSettings(stop_on=GOOD_DATA).for_model(paper)

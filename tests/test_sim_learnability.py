"""Textile type is learnable from the rendered frames, and not trivially: seen garments >> unseen > chance.

A softmax regression on the radial power spectrum of the max-contact frame (320x240, 8 textiles, 3 seen and
2 unseen garments each, 8 presses per garment, 5 of them for training). Seeded, so the numbers are fixed;
the margins say what must hold: textile is in the physics (far above chance on held-out presses of seen
garments) and garments of a textile differ (clearly worse on garments never seen, but still above chance).
"""

from clothcli.sim.garments import generate_garment
from clothcli.sim.learnability import textile_study

TEXTILES = ("cotton", "polyester", "broadcloth", "denim", "wool", "suit", "knit", "fleece")


def test_textile_is_learnable_on_seen_garments_and_harder_on_unseen_ones():
    result = textile_study(TEXTILES, seen_per_textile=3, unseen_per_textile=2, presses_per_garment=8,
                           train_presses=5, width=320, height=240, seed=0)
    print(result)
    assert result.n_seen_test == 8 * 3 * 3 and result.n_unseen_test == 8 * 2 * 8
    assert result.seen_accuracy >= 3.0 * result.chance
    assert result.seen_accuracy - result.unseen_accuracy >= 0.12
    assert result.unseen_accuracy >= 1.5 * result.chance


def test_two_garments_of_one_textile_differ_in_their_physics():
    denims = [g for g in (generate_garment(0, i) for i in range(153)) if g.textile == "denim"]
    periods = sorted(g.texture.period_mm for g in denims)
    assert len(denims) >= 5 and periods[-1] / periods[0] > 1.3
    assert len({round(g.texture.irregularity, 4) for g in denims}) == len(denims)

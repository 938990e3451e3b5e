"""Every property reaches the sensor through physics: within a textile, labels vary with their physical causes.

On the landed simulator durability, woolen, wind-proof, season and washing method were drawn independently
once the textile was chosen and nothing rendered read them. Here, for each of them, garments of ONE textile
that differ in the label differ in the physical parameter the causal table names, in the direction it says;
the textile's class shares stay those of its table; and the renderer shows the parameter.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from clothcli.schema import load_schema
from clothcli.sim.garments import CAUSES, ORDER, TEXTILES, generate_garment, quantile_class
from clothcli.sim.texture import fibre_noise, surface_relief

N_GARMENTS = 3000  # generate_garment is pure and quick: about 0.1 ms each


@pytest.fixture(scope="module")
def wardrobe():
    return [generate_garment(0, i) for i in range(N_GARMENTS)]


def _key(garment, prop: str) -> str:
    return load_schema().get(prop).classes[garment.labels[prop]].key


def _mixed(wardrobe, prop: str, low: str, high: str):
    """Per textile that has both classes: the garments of each."""
    out = {}
    for textile in TEXTILES:
        group = [g for g in wardrobe if g.textile == textile]
        lo = [g for g in group if _key(g, prop) == low]
        hi = [g for g in group if _key(g, prop) == high]
        if len(lo) >= 8 and len(hi) >= 8:
            out[textile] = (lo, hi)
    return out


def _yarn(g) -> float:
    return g.factors["yarn"]


def _warmth(g) -> float:
    return math.log(g.thickness_mm) + 2.0 * g.loft + g.wool_fraction


CASES = [  # property, low class, high class, physical parameter, textiles where it must hold (None: all mixed)
    ("durability", "not_durable", "durable", lambda g: _yarn(g) + g.factors["cover"], None),
    ("wind_proof", "not_wind_proof", "wind_proof", lambda g: -g.texture.openness - 0.02 * (g.texture.family == "net"),
     ("polyester", "denim", "corduroy", "fleece", "suit")),
    ("woolen", "not_woolen", "woolen", lambda g: g.texture.crimp, None),
    ("season", "summer", "winter", _warmth, None),
    ("washing_method", "machine_warm", "machine_cold", lambda g: -_yarn(g) + g.loft, None),
]


@pytest.mark.parametrize("prop, low, high, physical, textiles", CASES, ids=[c[0] for c in CASES])
def test_within_a_textile_the_label_follows_its_physical_cause(wardrobe, prop, low, high, physical, textiles):
    groups = _mixed(wardrobe, prop, low, high)
    if textiles:
        groups = {t: v for t, v in groups.items() if t in textiles}
    assert groups, f"no textile has both {low} and {high}"
    for textile, (lo, hi) in groups.items():
        a, b = np.array([physical(g) for g in lo]), np.array([physical(g) for g in hi])
        # the classes' distributions of their cause are clearly apart (AUROC-like: a random pair is ordered)
        ordered = float((b[:, None] > a[None, :]).mean())
        assert ordered > 0.7, (prop, textile, ordered)


def test_the_causal_table_covers_every_property_and_the_scales_cover_every_class():
    schema = load_schema()
    assert set(CAUSES) == set(schema.keys()) - {"textile_type"}
    for prop, order in ORDER.items():
        assert sorted(order) == sorted(c.key for c in schema.get(prop).classes)


def test_class_shares_stay_the_textiles_weights(wardrobe):
    cotton = [g for g in wardrobe if g.textile == "cotton"]
    assert len(cotton) > 200
    share_thin = np.mean([_key(g, "thickness") == "thin" for g in cotton])  # "thin:3 thick:1"
    share_warm = np.mean([_key(g, "washing_method") == "machine_warm" for g in cotton])  # "machine_warm:3 cold:2"
    assert share_thin == pytest.approx(0.75, abs=0.07) and share_warm == pytest.approx(0.6, abs=0.07)
    assert quantile_class("a:1 b:3", ("a", "b"), 0.2) == ("a", pytest.approx(0.8))
    assert quantile_class("a:1 b:3", ("b", "a"), 0.2)[0] == "b"  # cut along the physical order, not the listing


def test_gaps_between_yarns_leave_spots_the_gel_does_not_touch():
    cotton = next(g for g in (generate_garment(0, i) for i in range(200)) if g.textile == "cotton")
    tight = dataclasses.replace(cotton.texture, openness=0.0)
    loose = dataclasses.replace(cotton.texture, openness=0.15)
    shape, mm_per_px = (120, 160), 0.118
    r_tight, _ = surface_relief(tight, shape, mm_per_px, 0.3, np.random.default_rng(1))
    r_loose, _ = surface_relief(loose, shape, mm_per_px, 0.3, np.random.default_rng(1))
    deep = 0.1  # mm below the yarn tops: more than any weave relief, less than a gap
    assert (r_tight < -deep).mean() < 0.01 and 0.08 < (r_loose < -deep).mean() < 0.25


def test_wool_fibres_curl_where_others_lie_straight():
    def along(field: np.ndarray, angle: float, d_px: float) -> float:
        """Correlation of the fibre field with itself a third of a fibre further along the fibres' direction."""
        dy, dx = int(round(d_px * math.sin(angle))), int(round(d_px * math.cos(angle)))
        shifted = np.roll(np.roll(field, -dy, 0), -dx, 1)
        return float(np.corrcoef(field[20:-20, 20:-20].ravel(), shifted[20:-20, 20:-20].ravel())[0, 1])

    straight = fibre_noise(np.random.default_rng(3), (160, 160), 30.0, 0.4, crimp=0.0)
    curly = fibre_noise(np.random.default_rng(3), (160, 160), 30.0, 0.4, crimp=1.0)
    assert along(straight, 0.4, 10) > 0.4 and along(curly, 0.4, 10) < 0.2

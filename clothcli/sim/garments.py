"""Simulated garments: (seed, garment id) → labels drawn from a wardrobe-like joint distribution + hidden physics.

The textile type drives every other label through one readable table (TEXTILES below): a row gives, per
property, the classes a garment of that textile can have and their weights. The hidden physical parameters
(thickness in mm, compliance, surface texture, friction, bending) are then drawn from the LABELS, so a
property can only reach the sensors through physics: thickness decides the closure travel, smoothness the
texture amplitude, fuzziness the fibre fuzz, softness the compliance, and so on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from clothcli.schema import load_schema

GARMENT_STREAM = 0x6A2  # separates garment draws from every other seeded stream

# Surface texture families (texture.py renders each as a height field).
FAMILIES = ("plain", "twill", "rib", "knit", "pile", "fleece", "hairy", "net", "leather", "satin", "crepe", "basket")

# textile → (texture family, how often it appears in a wardrobe, per-property "class:weight" choices).
# Property order: thickness smoothness fuzziness softness stretchiness durability woolen wind_proof season washing
TEXTILES: dict[str, tuple[str, int, tuple[str, ...]]] = {
    "cotton": ("plain", 4, (
        "thin:3 thick:1", "smooth:2 normal:2", "not_fuzzy:2 a_little_fuzzy:1", "soft:2 not_soft:1",
        "not_stretchy:3 stretchy:1", "durable:2 not_durable:1", "not_woolen", "not_wind_proof",
        "all_season:2 summer:2 spring_fall:1", "machine_warm:3 machine_cold:2")),
    "satin": ("satin", 2, (
        "very_thin:3 thin:1", "very_smooth", "not_fuzzy", "soft", "not_stretchy:3 stretchy:1",
        "not_durable:2 durable:1", "not_woolen", "not_wind_proof", "all_season:2 summer:2",
        "machine_cold_gentle:2 hand_wash:2 dry_clean:1")),
    "polyester": ("plain", 3, (
        "very_thin:1 thin:3", "smooth:3 normal:1", "not_fuzzy", "soft:1 not_soft:1", "not_stretchy:2 stretchy:1",
        "durable", "not_woolen", "not_wind_proof:2 wind_proof:1", "all_season:2 summer:1 spring_fall:1",
        "machine_cold:3 machine_warm:1")),
    "denim": ("twill", 3, (
        "thick:3 very_thick:1", "normal:1 not_smooth:2 rough:1", "not_fuzzy:3 a_little_fuzzy:1",
        "not_soft:3 soft:1", "not_stretchy:3 stretchy:1", "durable", "not_woolen", "not_wind_proof:2 wind_proof:1",
        "spring_fall:3 all_season:1", "machine_cold:3 machine_warm:1")),
    "garbardine": ("twill", 2, (
        "thin:2 thick:2", "smooth:2 normal:1", "not_fuzzy", "not_soft:2 soft:1", "not_stretchy", "durable",
        "not_woolen:2 woolen:1", "wind_proof:2 not_wind_proof:1", "spring_fall:3 all_season:1",
        "dry_clean:2 machine_cold_gentle:1")),
    "broadcloth": ("plain", 2, (
        "thin:3 very_thin:1", "smooth:3 very_smooth:1", "not_fuzzy", "not_soft:2 soft:1", "not_stretchy",
        "durable:2 not_durable:1", "not_woolen", "not_wind_proof", "all_season:2 spring_fall:1 summer:1",
        "machine_warm:2 machine_cold:2")),
    "parka": ("plain", 2, (
        "extra_thick:3 very_thick:1", "smooth:2 normal:1", "not_fuzzy", "soft:2 not_soft:1", "not_stretchy",
        "durable", "not_woolen", "wind_proof", "winter", "machine_cold_gentle:2 machine_cold_gentle_no_tumble:1")),
    "leather": ("leather", 2, (
        "thick:2 very_thick:1", "smooth:2 normal:1", "not_fuzzy", "not_soft:3 soft:1", "not_stretchy", "durable",
        "not_woolen", "wind_proof", "spring_fall:2 winter:1", "dry_clean")),
    "crepe": ("crepe", 2, (
        "very_thin:3 thin:1", "normal:2 not_smooth:1", "not_fuzzy", "soft", "not_stretchy:2 stretchy:1",
        "not_durable:2 durable:1", "not_woolen", "not_wind_proof", "summer:3 all_season:1",
        "hand_wash:2 machine_cold_gentle:2 dry_clean:1")),
    "corduroy": ("rib", 2, (
        "thick:3 very_thick:1", "not_smooth:2 rough:1", "a_little_fuzzy:2 not_fuzzy:1", "soft:2 not_soft:1",
        "not_stretchy", "durable", "not_woolen", "not_wind_proof:2 wind_proof:1", "spring_fall:2 winter:2",
        "machine_cold:2 machine_warm:1")),
    "velvet": ("pile", 2, (
        "thin:1 thick:3", "very_smooth:1 smooth:2", "a_little_fuzzy:2 a_lot_fuzzy:1", "soft",
        "not_stretchy:2 stretchy:1", "not_durable:2 durable:1", "not_woolen", "not_wind_proof",
        "winter:2 spring_fall:1 all_season:1", "dry_clean:2 hand_wash:1")),
    "flannel": ("plain", 2, (
        "thick:3 thin:1", "normal:2 not_smooth:1", "a_little_fuzzy:2 a_lot_fuzzy:1", "soft", "not_stretchy",
        "durable", "not_woolen:2 woolen:1", "not_wind_proof", "winter:2 spring_fall:1",
        "machine_warm:2 machine_cold:1")),
    "fleece": ("fleece", 2, (
        "thick:2 very_thick:2", "not_smooth:3 normal:1", "a_lot_fuzzy:2 very_fuzzy:1", "soft",
        "stretchy:2 not_stretchy:1", "durable", "not_woolen", "not_wind_proof:2 wind_proof:1",
        "winter:3 spring_fall:1", "machine_cold:2 machine_cold_gentle:1")),
    "hairy": ("hairy", 2, (
        "thick:2 very_thick:1", "not_smooth:2 rough:1", "very_fuzzy:3 a_lot_fuzzy:1", "soft",
        "not_stretchy:1 stretchy:1", "not_durable:2 durable:1", "woolen:1 not_woolen:1", "not_wind_proof",
        "winter", "hand_wash:2 dry_clean:1")),
    "wool": ("twill", 3, (
        "thick:2 very_thick:2", "normal:2 not_smooth:1", "a_little_fuzzy:2 a_lot_fuzzy:1", "soft:2 not_soft:1",
        "not_stretchy:2 stretchy:1", "durable", "woolen", "wind_proof:1 not_wind_proof:1", "winter:3 spring_fall:1",
        "hand_wash:2 dry_clean:2")),
    "knit": ("knit", 3, (
        "thin:2 thick:2", "normal:3 smooth:1", "a_little_fuzzy:2 not_fuzzy:1", "soft", "stretchy",
        "durable:1 not_durable:1", "not_woolen:2 woolen:1", "not_wind_proof",
        "spring_fall:2 winter:1 all_season:1", "machine_cold_gentle:2 machine_cold:1")),
    "net": ("net", 1, (
        "very_thin:3 thin:1", "rough:2 not_smooth:1", "not_fuzzy", "not_soft:2 soft:1", "stretchy:2 not_stretchy:1",
        "not_durable:2 durable:1", "not_woolen", "not_wind_proof", "summer:3 all_season:1",
        "hand_wash:2 machine_cold_gentle_no_tumble:1")),
    "suit": ("twill", 2, (
        "thin:1 thick:3", "smooth:3 normal:1", "not_fuzzy:2 a_little_fuzzy:1", "not_soft:2 soft:1",
        "not_stretchy", "durable", "woolen:2 not_woolen:1", "not_wind_proof:2 wind_proof:1",
        "all_season:2 spring_fall:1 winter:1", "dry_clean")),
    "woven": ("basket", 2, (
        "thin:2 thick:2", "rough:2 not_smooth:2", "not_fuzzy:2 a_little_fuzzy:1", "not_soft:2 soft:1",
        "not_stretchy:2 stretchy:1", "durable", "not_woolen", "not_wind_proof",
        "summer:2 spring_fall:1 all_season:1", "machine_cold:2 machine_warm:1")),
    "other": ("", 1, (
        "very_thin:1 thin:2 thick:2 very_thick:1", "smooth:1 normal:2 not_smooth:1", "not_fuzzy:2 a_little_fuzzy:1",
        "soft:1 not_soft:1", "not_stretchy:2 stretchy:1", "durable:1 not_durable:1", "not_woolen:3 woolen:1",
        "not_wind_proof:2 wind_proof:1", "all_season:1 summer:1 spring_fall:1 winter:1",
        "machine_cold:1 machine_cold_gentle:1 hand_wash:1")),
}
PROPERTY_ORDER = ("thickness", "smoothness", "fuzziness", "softness", "stretchiness", "durability", "woolen",
                  "wind_proof", "season", "washing_method")

# Physics from labels: (low, high) ranges, drawn log-uniformly per garment.
THICKNESS_MM = {"very_thin": (0.12, 0.28), "thin": (0.3, 0.65), "thick": (0.7, 1.4), "very_thick": (1.5, 2.8),
                "extra_thick": (3.5, 6.0)}
TEXTURE_AMPLITUDE_MM = {"very_smooth": (0.003, 0.007), "smooth": (0.008, 0.018), "normal": (0.02, 0.035),
                        "not_smooth": (0.04, 0.06), "rough": (0.065, 0.1)}
FUZZ_MM = {"not_fuzzy": (0.0005, 0.002), "a_little_fuzzy": (0.006, 0.014), "a_lot_fuzzy": (0.018, 0.035),
           "very_fuzzy": (0.045, 0.08)}
PERIOD_MM = {"plain": (0.3, 0.8), "twill": (0.5, 1.2), "rib": (1.5, 3.5), "knit": (1.4, 3.0), "pile": (0.12, 0.25),
             "fleece": (0.4, 1.0), "hairy": (0.5, 1.4), "net": (1.5, 4.0), "leather": (0.4, 1.2),
             "satin": (0.15, 0.3), "crepe": (0.3, 0.8), "basket": (1.0, 2.2)}  # for "other", whose family is drawn

# How one textile's garments differ from each other (two denims are not alike): per textile the median
# structure period (thread, wale, loop or hole spacing, mm) and its log-normal spread across garments, and
# the range of the family's shape factor (twill steepness, rib duty, hole size...). Related textiles overlap
# (broadcloth/polyester/cotton shirtings, suit/garbardine worsteds), as in a real wardrobe.
WEAVE: dict[str, tuple[float, float, tuple[float, float]]] = {
    "cotton": (0.42, 0.35, (0.3, 0.7)), "satin": (0.2, 0.25, (0.3, 0.7)), "polyester": (0.3, 0.35, (0.3, 0.7)),
    "denim": (0.7, 0.25, (0.35, 0.75)), "garbardine": (0.36, 0.25, (0.6, 0.95)), "broadcloth": (0.24, 0.25, (0.3, 0.7)),
    "parka": (0.45, 0.35, (0.3, 0.7)), "leather": (0.7, 0.4, (0.3, 0.7)), "crepe": (0.5, 0.35, (0.3, 0.7)),
    "corduroy": (2.2, 0.35, (0.2, 0.8)), "velvet": (0.18, 0.25, (0.3, 0.7)), "flannel": (0.6, 0.3, (0.3, 0.7)),
    "fleece": (0.7, 0.35, (0.3, 0.7)), "hairy": (0.9, 0.4, (0.3, 0.7)), "wool": (0.95, 0.35, (0.2, 0.7)),
    "knit": (1.6, 0.3, (0.3, 0.7)), "net": (2.4, 0.4, (0.35, 0.8)), "suit": (0.42, 0.3, (0.45, 0.9)),
    "woven": (1.4, 0.35, (0.3, 0.7)),
}
IRREGULARITY = (0.02, 0.16)  # yarn wobble, fraction of the period, log-uniform per garment
FIBRE_LENGTH_MM = (0.3, 1.4)  # loose fibres' length, log-uniform per garment
FRICTION = {"satin": 0.25, "leather": 0.45, "plain": 0.5, "twill": 0.55, "crepe": 0.55, "net": 0.5, "rib": 0.65,
            "knit": 0.6, "pile": 0.6, "fleece": 0.8, "hairy": 0.8, "basket": 0.6}


@dataclass(frozen=True)
class Texture:
    family: str
    period_mm: float  # the weave / wale / loop / hole spacing
    orientation_rad: float  # warp direction in the garment's own frame
    amplitude_mm: float  # relief depth of the structure
    fuzz_mm: float  # amplitude of loose fibres on top
    aspect: float  # family-specific shape factor (twill slope, rib duty, hole size, ...)
    irregularity: float  # yarn wobble, fraction of the period
    fibre_mm: float  # length of the loose fibres
    seed: int  # fixes the garment's own irregularities


@dataclass(frozen=True)
class Garment:
    garment_id: int
    seed: int
    textile: str
    labels: dict[str, int]  # schema property key → class index (ground truth of the simulator)
    texture: Texture
    thickness_mm: float  # one layer, uncompressed
    compliance: float  # 0 stiff … 1 very soft: how far the layer compresses and how much it blurs texture
    stretch: float  # 0 … 1: in-plane give (knits)
    friction: float  # fabric-on-elastomer friction coefficient
    bending_mm: float  # bending length: stiff cloth makes broad low folds, limp cloth narrow high ones
    size_m: tuple[float, float]  # length, width on the table
    centre_m: tuple[float, float]
    rotation_rad: float


def _choose(rng: np.random.Generator, spec: str) -> str:
    options = [part.split(":") for part in spec.split()]
    keys = [o[0] for o in options]
    weights = np.array([float(o[1]) if len(o) > 1 else 1.0 for o in options])
    return keys[int(rng.choice(len(keys), p=weights / weights.sum()))]


def _log_uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


@lru_cache(maxsize=64)
def textile_deck(seed: int) -> tuple[str, ...]:
    """The wardrobe: every textile at least once, common ones more often, shuffled by the generator seed."""
    deck = [name for name, (_, weight, _) in TEXTILES.items() for _ in range(weight)]
    order = np.random.default_rng([seed, GARMENT_STREAM, 1]).permutation(len(deck))
    return tuple(deck[i] for i in order)


def generate_garment(seed: int, garment_id: int) -> Garment:
    """The garment `garment_id` of the wardrobe `seed`: deterministic, no global state."""
    schema = load_schema()
    deck = textile_deck(seed)
    textile = deck[garment_id % len(deck)]
    family, _, choices = TEXTILES[textile]
    rng = np.random.default_rng([seed, GARMENT_STREAM, 2, garment_id])
    if not family:
        family = FAMILIES[int(rng.integers(len(FAMILIES)))]
    keys = {prop: _choose(rng, spec) for prop, spec in zip(PROPERTY_ORDER, choices, strict=True)}
    labels = {prop: schema.get(prop).parse_value(key) for prop, key in keys.items()}
    labels["textile_type"] = schema.get("textile_type").parse_value(textile)
    labels = {key: labels[key] for key in schema.keys()}

    thickness_mm = _log_uniform(rng, THICKNESS_MM[keys["thickness"]])
    soft = keys["softness"] == "soft"
    stretch = float(rng.uniform(0.5, 0.9) if keys["stretchiness"] == "stretchy" else rng.uniform(0.02, 0.2))
    compliance = float(np.clip(rng.uniform(0.45, 0.85) if soft else rng.uniform(0.1, 0.4), 0, 1))
    compliance = float(np.clip(compliance + 0.15 * stretch + (0.1 if family in ("fleece", "hairy", "pile") else 0),
                               0.05, 0.98))
    if textile in WEAVE:
        median_mm, spread, aspect_range = WEAVE[textile]
        period_mm = float(median_mm * math.exp(np.clip(rng.normal(0.0, spread), -2.0, 2.0)))
    else:
        period_mm, aspect_range = _log_uniform(rng, PERIOD_MM[family]), (0.3, 0.7)
    texture = Texture(
        family=family,
        period_mm=period_mm,
        orientation_rad=float(rng.uniform(0, math.pi)),
        amplitude_mm=_log_uniform(rng, TEXTURE_AMPLITUDE_MM[keys["smoothness"]]),
        fuzz_mm=_log_uniform(rng, FUZZ_MM[keys["fuzziness"]]),
        aspect=float(rng.uniform(*aspect_range)),
        irregularity=_log_uniform(rng, IRREGULARITY),
        fibre_mm=_log_uniform(rng, FIBRE_LENGTH_MM),
        seed=int(rng.integers(2**31)),
    )
    friction = float(np.clip(FRICTION[family] * rng.uniform(0.85, 1.15), 0.1, 1.2))
    # bending length grows with thickness and stiffness (a cube-root law for plates, loosely)
    bending_mm = float(12.0 * (thickness_mm / 0.5) ** 0.45 * (1.6 - compliance) * rng.uniform(0.8, 1.25))
    return Garment(
        garment_id=int(garment_id), seed=int(seed), textile=textile, labels=labels, texture=texture,
        thickness_mm=thickness_mm, compliance=compliance, stretch=stretch, friction=friction, bending_mm=bending_mm,
        size_m=(float(rng.uniform(0.32, 0.48)), float(rng.uniform(0.24, 0.36))),
        centre_m=(float(rng.uniform(-0.03, 0.03)), float(rng.uniform(-0.03, 0.03))),
        rotation_rad=float(rng.uniform(-0.35, 0.35)),
    )

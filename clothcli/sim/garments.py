"""Simulated garments: (seed, garment id) → labels and the hidden physics that cause what the sensors see.

The textile type sets which classes a garment can have and how often (TEXTILES below: per property the
classes and their weights, a wardrobe's proportions). WITHIN a textile, every label varies together with
the physical parameters that cause it, as on real cloth (the causal table CAUSES below, repeated in the
README): each property has a score on a physical scale (thickness in mm, relief depth, fibre fuzz,
compliance, stretch; and for the other five a mix of yarn coarseness, weave cover, loft and wool content);
the garment's class is the quantile of that score among the textile's classes, ordered along the scale
(ORDER), so the textile's weights stay its class shares. The physical parameters are then rendered:
no label enters physics.py, press.py or texture.py, only the parameters do.

Five scores are not wholly physical: `LABEL_NOISE` of their variance is what no touch can tell (the
occasion a garment was made for, a coating, a labeller's call; the paper's satin pajama).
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


# ---- the causal table ------------------------------------------------------------------------------
# property → (the physical parameters that cause it, how the sensors see them). Repeated in the README.
CAUSES: dict[str, tuple[str, str]] = {
    "thickness": ("thickness_mm", "closure travel and contact width, the fold's bend at the crest, press spread"),
    "smoothness": ("texture.amplitude_mm", "depth of the imprinted weave relief"),
    "fuzziness": ("texture.fuzz_mm, texture.fibre_mm", "loose fibres that touch first and flatten as the force rises"),
    "softness": ("compliance", "force rise over the closure, blur of the relief, press spread"),
    "stretchiness": ("stretch", "shear of the markers as the fold is drawn in"),
    "durability": ("yarn coarseness (period), weave cover", "yarn spacing of the weave, gaps between the yarns"),
    "woolen": ("wool_fraction", "crimped (curly) fibres, hairy yarns"),
    "wind_proof": ("weave cover (texture.openness), thickness_mm",
                   "gaps between the yarns where the gel touches nothing, closure travel"),
    "season": ("thickness_mm, loft, wool_fraction", "closure travel, early give of lofty cloth, crimped fibres"),
    "washing_method": ("yarn fineness, wool_fraction, loft, weave cover",
                       "fine yarn spacing, crimped fibres, soft early give, open weave"),
}
# Classes along each property's physical scale, low to high (a textile's classes are cut in this order).
ORDER: dict[str, tuple[str, ...]] = {
    "thickness": ("very_thin", "thin", "thick", "very_thick", "extra_thick"),
    "smoothness": ("very_smooth", "smooth", "normal", "not_smooth", "rough"),
    "fuzziness": ("not_fuzzy", "a_little_fuzzy", "a_lot_fuzzy", "very_fuzzy"),
    "softness": ("not_soft", "soft"),
    "stretchiness": ("not_stretchy", "stretchy"),
    "durability": ("not_durable", "durable"),
    "woolen": ("not_woolen", "woolen"),
    "wind_proof": ("not_wind_proof", "wind_proof"),
    "season": ("summer", "all_season", "spring_fall", "winter"),  # warmth
    "washing_method": ("machine_warm", "machine_cold", "machine_cold_gentle", "machine_cold_gentle_no_tumble",
                       "hand_wash", "dry_clean"),  # delicacy
}
# The five properties without a scale of their own: weights of the garment's physical factors in their
# score (each factor a standard normal: yarn coarseness, weave cover, loft, wool content, and the
# thickness label's own latent).
SCORES: dict[str, dict[str, float]] = {
    "durability": {"yarn": 0.7, "cover": 0.7},  # thick yarns, tightly woven
    "woolen": {"wool": 1.0},
    "wind_proof": {"cover": 0.8, "thickness": 0.45},  # no gaps between the yarns, and many fibres in the way
    "season": {"thickness": 0.6, "loft": 0.6, "wool": 0.35},  # warmth: still air in a thick, lofty, woolly layer
    "washing_method": {"yarn": -0.6, "wool": 0.5, "loft": 0.35, "cover": -0.3},  # delicacy: fine, woolly, lofty, open
}
LABEL_NOISE = 0.3  # share of these five scores' variance that no touch can tell (occasion, coating, labeller)
FACTORS = ("yarn", "cover", "loft", "wool")
# weave cover: yarn diameter / yarn spacing, per family (low, high); the open area between yarns is
# OPEN_GAIN × (1 - cover)², zero where no gaps can show (a hide, a pile that hides them)
COVER = (0.55, 0.98)
OPEN_GAIN = {"plain": 1.0, "twill": 0.7, "basket": 1.2, "rib": 0.5, "knit": 1.5, "net": 0.0, "leather": 0.0,
             "satin": 0.4, "crepe": 1.0, "pile": 0.15, "fleece": 0.2, "hairy": 0.2}
# loft: the share of the layer that is still air and gives at the first touch, per family (low, high)
LOFT = {"plain": (0.0, 0.4), "twill": (0.0, 0.4), "basket": (0.0, 0.4), "rib": (0.1, 0.6), "knit": (0.2, 0.8),
        "net": (0.0, 0.2), "leather": (0.0, 0.1), "satin": (0.0, 0.2), "crepe": (0.05, 0.35), "pile": (0.3, 0.8),
        "fleece": (0.5, 1.0), "hairy": (0.4, 1.0)}
WOOL_HAIR_MM = 0.004  # extra fibre fuzz of an all-wool yarn (woollen yarns are hairy)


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
    openness: float = 0.0  # share of the area that is gaps between the yarns (the gel touches nothing there)
    crimp: float = 0.0  # 0 straight fibres … 1 the curly, crimped fibres of wool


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
    loft: float = 0.0  # share of the layer that is air: gives at the first touch
    wool_fraction: float = 0.0  # wool content of the fibres
    cover: float = 1.0  # yarn diameter / yarn spacing: how tightly it is woven
    factors: dict[str, float] | None = None  # the latent physical factors (standard normals), for studies


def _log_uniform(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    lo, hi = bounds
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))


def _log_lerp(bounds: tuple[float, float], t: float) -> float:
    lo, hi = bounds
    return float(math.exp(math.log(lo) + t * (math.log(hi) - math.log(lo))))


def _lerp(bounds: tuple[float, float], t: float) -> float:
    return float(bounds[0] + t * (bounds[1] - bounds[0]))


def _cdf(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def quantile_class(spec: str, order: tuple[str, ...], u: float) -> tuple[str, float]:
    """The textile's class at quantile `u` of its score, classes cut along `order` by their weights;
    and where in that class's share `u` lies (0…1), which places the garment on the class's physical range."""
    options = [part.split(":") for part in spec.split()]
    weights = {o[0]: float(o[1]) if len(o) > 1 else 1.0 for o in options}
    keys = sorted(weights, key=order.index)
    total = sum(weights.values())
    lo = 0.0
    for key in keys:
        hi = lo + weights[key] / total
        if u < hi or key == keys[-1]:
            return key, float(np.clip((u - lo) / max(hi - lo, 1e-12), 0.0, 1.0))
        lo = hi
    raise AssertionError("unreachable")


def property_score(prop: str, z: dict[str, float], noise: float) -> float:
    """A standard-normal score of `prop`: its weighted physical factors, plus the untouchable part."""
    weights = SCORES[prop]
    physical = sum(w * z[name] for name, w in weights.items()) / math.sqrt(sum(w * w for w in weights.values()))
    return math.sqrt(1.0 - LABEL_NOISE) * physical + math.sqrt(LABEL_NOISE) * noise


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
    specs = dict(zip(PROPERTY_ORDER, choices, strict=True))
    rng = np.random.default_rng([seed, GARMENT_STREAM, 2, garment_id])
    if not family:
        family = FAMILIES[int(rng.integers(len(FAMILIES)))]
    z = {name: float(np.clip(rng.standard_normal(), -2.5, 2.5)) for name in (*FACTORS, *PROPERTY_ORDER[:5])}
    keys: dict[str, str] = {}
    within: dict[str, float] = {}
    for prop in PROPERTY_ORDER:
        score = z[prop] if prop not in SCORES else property_score(prop, z, float(rng.standard_normal()))
        keys[prop], within[prop] = quantile_class(specs[prop], ORDER[prop], _cdf(score))
    labels = {prop: schema.get(prop).parse_value(key) for prop, key in keys.items()}
    labels["textile_type"] = schema.get("textile_type").parse_value(textile)
    labels = {key: labels[key] for key in schema.keys()}

    u = {name: _cdf(z[name]) for name in FACTORS}
    wool_options = specs["woolen"].split()
    if not any(o.startswith("woolen") for o in wool_options):
        wool = 0.0
    elif all(o.startswith("woolen") for o in wool_options):
        wool = 0.6 + 0.4 * u["wool"]
    else:
        wool = u["wool"]
    loft = _lerp(LOFT[family], u["loft"])
    cover = _lerp(COVER, u["cover"])
    thickness_mm = _log_lerp(THICKNESS_MM[keys["thickness"]], within["thickness"])
    stretch = _lerp((0.5, 0.9) if keys["stretchiness"] == "stretchy" else (0.02, 0.2), within["stretchiness"])
    compliance = _lerp((0.45, 0.85) if keys["softness"] == "soft" else (0.1, 0.4), within["softness"])
    compliance = float(np.clip(compliance + 0.15 * stretch + 0.15 * loft, 0.05, 0.98))
    if textile in WEAVE:  # coarser yarns sit further apart: the factor spreads the textile's weave period
        median_mm, spread, aspect_range = WEAVE[textile]
        period_mm = float(median_mm * math.exp(np.clip(spread * z["yarn"], -2.0 * spread, 2.0 * spread)))
    else:
        period_mm, aspect_range = _log_lerp(PERIOD_MM[family], u["yarn"]), (0.3, 0.7)
    aspect = float(rng.uniform(*aspect_range))
    if family == "net":  # a net's holes are its open area: looser nets have bigger holes
        aspect = _lerp((0.35, 0.8), 1.0 - u["cover"])
    texture = Texture(
        family=family,
        period_mm=period_mm,
        orientation_rad=float(rng.uniform(0, math.pi)),
        amplitude_mm=_log_lerp(TEXTURE_AMPLITUDE_MM[keys["smoothness"]], within["smoothness"]),
        fuzz_mm=_log_lerp(FUZZ_MM[keys["fuzziness"]], within["fuzziness"]) + WOOL_HAIR_MM * wool,
        aspect=aspect,
        irregularity=_log_uniform(rng, IRREGULARITY),
        fibre_mm=_log_uniform(rng, FIBRE_LENGTH_MM),
        seed=int(rng.integers(2**31)),
        openness=float(OPEN_GAIN[family] * (1.0 - cover) ** 2),
        crimp=float(wool),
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
        loft=loft, wool_fraction=float(wool), cover=cover, factors=z,
    )

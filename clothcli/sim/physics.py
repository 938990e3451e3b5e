"""Grip physics: what the fingers close on, and the width/force of a constant-speed closure.

Given the fingertip pose and the scene, the cloth profile between the fingers decides the outcome:
- miss: nothing rises above the fingertips between the fingers (they straddle no fold, or only grazed it);
- slip: a fold is caught but slides out as the force rises (low or wide fold, bad angle to the fold,
  low friction, and chance);
- hold: the doubled fabric is squeezed until the force limit.
The doubled layer (2 × thickness) meets the fingers at its uncompressed width; the force then rises as
the fabric compresses (compliance) in series with the elastomer, so thick soft cloth takes many frames
and thin cloth few; a lofty layer gives first, at the lightest touch.

A grip that makes contact is not always a good one (the paper had such grips marked invalid by hand).
What the fingers met decides it here, from the scene: the fold ends or the garment's edge inside the pad
(partial coverage), a hem or seam under the pad (its ridge takes the force), a fold caught only at the
fingertips' edge (the gel gets a light share of the force), a low-friction fold closed at an angle (it
creeps along the gel as the force rises). `GripOutcome.quality` names the causes; the renderer draws them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clothcli.rig.protocols import Pose
from clothcli.sim.scene import Scene

GEL_TRAVEL_AT_20N_MM = 0.9  # elastomer + finger give at 20 N (power 2/3, Hertz-like)
MIN_ENGAGEMENT_MM = 1.5  # cloth less than this above the fingertips is pushed away, not caught
SAMPLE_STEP_MM = 0.5
HOLD_BIAS = -0.25  # sets the overall success rate; tuned so random wrinkle candidates get the paper's ~57 % contact
MISS_SHARE_OF_FAILURES = 0.6  # a failed grasp loses the fold before touching (miss) or after (slip)
PAD_ALONG_MM = 18.0  # the gel's extent along the fold (image columns)
COVER_RISE_SHARE = 0.7  # cloth along the pad must rise this share of the crest's height to be gathered
PARTIAL_BELOW = 0.85  # coverage of the pad under which a grip counts as partial
HEM_MM = 12.0  # a hem (folded-over edge, stitched) runs this far in from the garment's outline
SEAM_HALF_MM = 5.0  # a seam's allowance either side of its stitch line
LIGHT_BELOW = 0.6  # share of the grip force reaching the gel under which a grip counts as light
CREEP_BAD_MM = 0.3  # slide of the fold along the gel during the closure over which a grip counts as creeping


@dataclass(frozen=True)
class GripOutcome:
    kind: str  # "hold", "slip" or "miss"
    engagement_mm: float  # cloth crest above the fingertips
    fold_width_mm: float  # width of the cloth above the fingertips, along the closing axis
    angle_to_fold_rad: float  # 0 = closing straight across the fold
    fold_direction_rad: float  # along the fold, world frame
    fold_height_mm: float
    contact_width_mm: float  # gripper width at which the doubled fabric is met
    slip_force_n: float  # force at which a slipping fold lets go (inf when it holds)
    hold_probability: float
    force_grid_n: np.ndarray  # force law: force at each compression in compression_grid_mm
    compression_grid_mm: np.ndarray
    coverage_mm: tuple[float, float] = (-PAD_ALONG_MM / 2, PAD_ALONG_MM / 2)  # cloth along the pad (from its centre)
    seam: tuple[float, float, float] | None = None  # (offset mm across the pad, angle to the fold, ridge height mm)
    gel_force_share: float = 1.0  # share of the grip force that presses the cloth into the gel
    creep_mm: float = 0.0  # how far the fold slides along the gel as the force rises

    @property
    def coverage(self) -> float:
        return float(max(self.coverage_mm[1] - self.coverage_mm[0], 0.0) / PAD_ALONG_MM)

    @property
    def quality(self) -> str:
        """'good', or the causes of a poor grip joined by '+': partial, seam, light, creep ('' for a miss)."""
        if self.kind == "miss":
            return ""
        causes = [name for name, bad in (("partial", self.coverage < PARTIAL_BELOW), ("seam", self.seam is not None),
                                         ("light", self.gel_force_share < LIGHT_BELOW),
                                         ("creep", self.creep_mm > CREEP_BAD_MM)) if bad]
        return "+".join(causes) or "good"

    def force_at(self, width_mm: float) -> float:
        """Force at a finger width, before any slip (0 before the fabric is met)."""
        if self.kind == "miss":
            return 0.0
        squeeze = self.contact_width_mm - width_mm
        if squeeze <= 0:
            return 0.0
        return float(np.interp(squeeze, self.compression_grid_mm, self.force_grid_n))

    def width_at_force(self, force_n: float) -> float:
        return float(self.contact_width_mm - np.interp(force_n, self.force_grid_n, self.compression_grid_mm))


def force_law(thickness_mm: float, compliance: float, max_force_n: float, loft: float = 0.0
              ) -> tuple[np.ndarray, np.ndarray]:
    """Compression (mm) of doubled fabric + elastomer at each force, tabulated (monotone, for inversion).

    The fibre mass compresses with the compliance; a lofty layer's air gives first, under a newton or so."""
    force = np.linspace(0.0, max(max_force_n, 1.0) * 1.5, 256)
    compressible_mm = 2.0 * thickness_mm * (0.2 + 0.45 * compliance)
    f0_n = 1.5 + 9.0 * (1.0 - compliance)  # soft cloth gives early
    cloth = compressible_mm * (1.0 - np.exp(-force / f0_n))
    air = 2.0 * thickness_mm * 0.5 * loft * (1.0 - np.exp(-force / 0.6))
    gel = GEL_TRAVEL_AT_20N_MM * (force / 20.0) ** (2.0 / 3.0)
    return force, cloth + air + gel


def _wrap_half_pi(angle: float) -> float:
    """|angle| folded into [0, π/2]: the angle between two undirected lines."""
    a = abs(math.remainder(angle, math.pi))
    return min(a, math.pi - a)


def decide_grip(scene: Scene, pose: Pose, open_width_mm: float, force_limit_n: float,
                rng: np.random.Generator) -> GripOutcome:
    garment = scene.garment
    c, s = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    half = max(open_width_mm, 1.0) / 2.0
    offsets_mm = np.arange(-half, half + 1e-9, SAMPLE_STEP_MM)
    xs, ys = pose.x_m + offsets_mm * 1e-3 * c, pose.y_m + offsets_mm * 1e-3 * s
    profile_mm = scene.height_at(xs, ys) * 1e3
    above = profile_mm - pose.z_m * 1e3
    crest = int(np.argmax(above))
    engagement = float(above[crest])
    forces, compression = force_law(garment.thickness_mm, garment.compliance, force_limit_n, garment.loft)
    width_above = float((above > 0).sum() * SAMPLE_STEP_MM)
    x_c, y_c = float(xs[crest]), float(ys[crest])
    fold = scene.dominant_fold(x_c, y_c)
    if fold is not None:
        fold_dir, fold_h = fold.direction_rad, fold.height_m * 1e3
    else:  # flat cloth: the ridge direction is whatever the local slope says
        fold_dir, fold_h = pose.yaw_rad + math.pi / 2, 0.0
    angle = _wrap_half_pi(pose.yaw_rad - (fold_dir + math.pi / 2))
    contact_width = min(open_width_mm, 2.0 * garment.thickness_mm + 0.2)
    common = dict(engagement_mm=engagement, fold_width_mm=width_above, angle_to_fold_rad=angle,
                  fold_direction_rad=fold_dir, fold_height_mm=fold_h, contact_width_mm=contact_width,
                  force_grid_n=forces, compression_grid_mm=compression)
    if engagement < MIN_ENGAGEMENT_MM:  # nothing between the fingers, or only grazed
        return GripOutcome(kind="miss", slip_force_n=0.0, hold_probability=0.0, **common)
    pinned_mm = float(max(above[0], above[-1], 0.0))  # a finger came down on the cloth, not beside the fold
    p_hold = hold_probability(engagement, width_above, angle, garment.friction, garment.bending_mm,
                              garment.thickness_mm, pinned_mm)
    if rng.random() < p_hold:
        kind, slip_force = "hold", math.inf
    elif rng.random() < MISS_SHARE_OF_FAILURES:  # the fold collapsed or slid away before the fingers met it
        return GripOutcome(kind="miss", slip_force_n=0.0, hold_probability=p_hold, **common)
    else:
        kind, slip_force = "slip", float(force_limit_n * rng.uniform(0.04, 0.3))
    quality = grip_quality(scene, x_c, y_c, pose.z_m, pose.yaw_rad + math.pi / 2, engagement, pinned_mm, angle, rng)
    return GripOutcome(kind=kind, slip_force_n=slip_force, hold_probability=p_hold, **common, **quality)


def grip_quality(scene: Scene, x_m: float, y_m: float, z_m: float, pad_dir: float, engagement_mm: float,
                 pinned_mm: float, angle_to_fold_rad: float, rng: np.random.Generator) -> dict:
    """What the pad met, from the scene at the caught crest: coverage along the pad (a fold crossing it
    obliquely, a fold's end, the garment's edge), a hem or seam under it, the share of the force the gel
    gets, the creep of the fold along the gel."""
    garment = scene.garment
    along_mm = np.linspace(-PAD_ALONG_MM / 2, PAD_ALONG_MM / 2, 37)
    c, s = math.cos(pad_dir), math.sin(pad_dir)
    xs, ys = x_m + along_mm * 1e-3 * c, y_m + along_mm * 1e-3 * s
    # the cloth that rises past the pad's lower edge is gathered between the pads; below that it is not
    cloth = (scene.height_at(xs, ys) - z_m) * 1e3 >= max(COVER_RISE_SHARE * engagement_mm, 1.0)
    cloth &= garment_inside(garment, xs, ys)
    covered = along_mm[cloth]
    coverage = (float(covered.min()), float(covered.max())) if covered.size else (0.0, 0.0)
    fold_dir = pad_dir  # the fold is squeezed into the pad's direction
    seam = seam_under_pad(garment, x_m, y_m, fold_dir)
    # a fold barely above the fingertips is caught at the pad's lower edge, a pinned flank takes force too
    share = float(np.clip((engagement_mm - MIN_ENGAGEMENT_MM) / 4.0, 0.1, 1.0) / (1.0 + 0.5 * min(pinned_mm, 4.0)))
    # a slippery fold closed at an angle slides along the gel as the force rises (stretchy cloth gives more)
    slide = (angle_to_fold_rad / (math.pi / 2)) * (1.0 + garment.stretch) / max(garment.friction, 0.1)
    creep = float(1.2 * slide * rng.uniform(0.3, 1.0))
    return dict(coverage_mm=coverage, seam=seam, gel_force_share=share, creep_mm=creep)


def garment_frame(garment, x_m, y_m):  # noqa: ANN001, ANN201 - arrays or floats
    """Points in the garment's own frame (u along its length, v across), metres, from its centre."""
    c, s = math.cos(garment.rotation_rad), math.sin(garment.rotation_rad)
    dx, dy = np.asarray(x_m) - garment.centre_m[0], np.asarray(y_m) - garment.centre_m[1]
    return dx * c + dy * s, -dx * s + dy * c


def garment_inside(garment, x_m, y_m) -> np.ndarray:  # noqa: ANN001
    u, v = garment_frame(garment, x_m, y_m)
    return (np.abs(u) <= garment.size_m[0] / 2) & (np.abs(v) <= garment.size_m[1] / 2)


def seam_under_pad(garment, x_m: float, y_m: float, fold_dir: float) -> tuple[float, float, float] | None:  # noqa: ANN001
    """A hem along the outline, or the garment's one seam (along its length, at a place its seed fixes),
    within reach of the pad: (offset of the stitch line from the pad centre in mm, its angle to the fold,
    ridge height in mm: the seam allowance adds two layers)."""
    u, v = (float(a) for a in garment_frame(garment, x_m, y_m))
    half_l, half_w = garment.size_m[0] / 2 * 1e3, garment.size_m[1] / 2 * 1e3
    u_mm, v_mm = u * 1e3, v * 1e3
    seam_v_mm = (np.random.default_rng([garment.seed, garment.garment_id, 0x5EA]).uniform(-0.3, 0.3)
                 * garment.size_m[1] * 1e3)
    lines = [  # (distance of the point to the stitch line in mm, the line's direction, half width of its ridge)
        (half_l - abs(u_mm) - HEM_MM / 2, math.pi / 2, HEM_MM / 2),
        (half_w - abs(v_mm) - HEM_MM / 2, 0.0, HEM_MM / 2),
        (v_mm - seam_v_mm, 0.0, SEAM_HALF_MM),
    ]
    reach = [(d, a) for d, a, half in lines if abs(d) < half]
    if not reach:
        return None
    distance, direction = min(reach, key=lambda item: abs(item[0]))
    angle = math.remainder(direction + garment.rotation_rad - fold_dir, math.pi)
    return (float(distance), float(angle), float(2.0 * garment.thickness_mm))


def hold_probability(engagement_mm: float, caught_width_mm: float, angle_to_fold_rad: float, friction: float,
                     bending_mm: float, thickness_mm: float, pinned_mm: float) -> float:
    """Chance that the closing fingers gather the fold into a doubled layer and hold it (a logistic in physics).

    - the more cloth stands above the fingertips, the more is gathered (saturating past the gel's window);
    - a caught part much wider than it is high buckles and slides out under the fingertips as they close;
    - fingers closing at an angle to the fold push it aside rather than across;
    - fabric-on-gel friction holds, stiff cloth (long bending length) springs back out, very thin cloth
      slips between the fingertips' edges;
    - a finger that came down on the fold's flank pins the cloth to the table, and it cannot be gathered.
    """
    aspect = caught_width_mm / max(engagement_mm, 1e-3)
    score = (HOLD_BIAS
             + 1.0 * (min(engagement_mm, 15.0) - 8.0) / 3.0
             - 0.9 * (min(aspect, 5.0) - 1.8)
             - 5.0 * (angle_to_fold_rad / (math.pi / 2)) ** 2
             + 4.0 * (friction - 0.55)
             - 0.8 * (bending_mm / 15.0 - 1.0)
             - 0.6 * max(0.35 - thickness_mm, 0.0) / 0.25
             - 0.8 * min(pinned_mm, 5.0))
    return 1.0 / (1.0 + math.exp(-score))


@dataclass(frozen=True)
class Closure:
    """One closure: a quick approach until the fingers meet the cloth, then constant slow speed to the force limit.

    The approach phase stands for the gripper's finger-contact approach (`sim.gripper_approach_speed_mm_s`;
    0 closes at the commanded slow speed all the way, which from a wide opening takes hundreds of frames).
    """

    start_s: float
    start_width_mm: float
    speed_mm_s: float
    force_limit_n: float
    outcome: GripOutcome
    approach_speed_mm_s: float = 0.0
    approach_margin_mm: float = 1.0

    @property
    def slow_from_mm(self) -> float:
        """Width at which the closure slows to the commanded speed."""
        if self.approach_speed_mm_s <= self.speed_mm_s:
            return self.start_width_mm
        target = 0.0 if self.outcome.kind == "miss" else self.outcome.contact_width_mm + self.approach_margin_mm
        return min(self.start_width_mm, target)

    def _approach_s(self, slow_from: float) -> float:
        return (self.start_width_mm - slow_from) / self.approach_speed_mm_s if slow_from < self.start_width_mm else 0.0

    def width_at_time(self, time_s: float) -> float:
        elapsed = max(time_s - self.start_s, 0.0)
        slow_from = self.slow_from_mm
        fast_s = self._approach_s(slow_from)
        if elapsed < fast_s:
            return self.start_width_mm - self.approach_speed_mm_s * elapsed
        return slow_from - self.speed_mm_s * (elapsed - fast_s)

    def time_at_width(self, width_mm: float) -> float:
        slow_from = self.slow_from_mm
        fast_s = self._approach_s(slow_from)
        if width_mm >= slow_from:
            return self.start_s + (self.start_width_mm - width_mm) / max(self.approach_speed_mm_s, 1e-9)
        return self.start_s + fast_s + (slow_from - width_mm) / self.speed_mm_s

    def _hold_width_mm(self) -> float:
        """Where the fingers stop: at the force limit on held cloth, else fully closed."""
        o = self.outcome
        if o.kind == "hold":
            return min(max(o.width_at_force(self.force_limit_n), 0.0), self.start_width_mm)
        return 0.0

    def slip_time_s(self) -> float:
        o = self.outcome
        if o.kind != "slip":
            return math.inf
        return self.time_at_width(o.width_at_force(o.slip_force_n))

    def state_at(self, time_s: float) -> tuple[float, float, bool, bool]:
        """(width_mm, force_n, moving, blocked) at a time."""
        stop = self._hold_width_mm()
        width = max(self.width_at_time(time_s), stop)
        if self.outcome.kind == "slip" and time_s >= self.slip_time_s():
            return width, 0.0, width > 0.0, False
        force = min(self.outcome.force_at(width), self.force_limit_n)
        blocked = self.outcome.kind == "hold" and width <= stop + 1e-9
        if blocked:
            force = self.force_limit_n
        moving = not blocked and width > 0.0
        return width, force, moving, blocked

"""The real GelSight frames that ship with the `taxim` package: two packs of ball presses with their background.

`gelsight`: 48 presses of a 4 mm ball all over a lab GelSight (the sensor of the paper's era), 640x480;
`gelsight_mini`: 24 presses near the centre of a GelSight Mini, 640x480. Each pack holds the real no-contact
frame `f0` and, per press, the annotated contact centre and radius (pixels). Frames are stored BGR; here RGB.

Used by the renderer's fidelity check (`fidelity.py`) and by the contact verdict's evaluation on real frames
(`verdict_cases`): every press must be a contact, and the background under every drift a real sensor shows
(see `drift.py`) must not.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

from clothcli.sim.drift import Drift

SENSORS = ("gelsight", "gelsight_mini")
FAR_FROM_PRESS = (2.5, 4.0)  # annotated radii: f0 inside the first, the real frame beyond the second (README)


def calib_dir(sensor: str) -> Path | None:
    """The installed taxim package's calibration folder of `sensor`, or None when taxim is missing."""
    if sensor not in SENSORS:
        raise ValueError(f"unknown GelSight pack {sensor!r}; expected one of {', '.join(SENSORS)}")
    try:
        import taxim.calibration as calibration
    except ImportError:
        return None
    path = Path(calibration.CALIB_GELSIGHT if sensor == "gelsight" else calibration.CALIB_GELSIGHT_MINI)
    return path if (path / "polycalib.npz").exists() and (path / "dataPack.npz").exists() else None


@dataclass(frozen=True)
class BallPresses:
    sensor: str
    frames_rgb: np.ndarray  # (n, 480, 640, 3) uint8, real
    background_rgb: np.ndarray  # (480, 640, 3) uint8, real f0
    centres_px: np.ndarray  # (n, 2) x, y at 640x480
    radii_px: np.ndarray  # (n,)

    def __len__(self) -> int:
        return len(self.frames_rgb)


@lru_cache(maxsize=2)
def load_ball_presses(sensor: str = "gelsight") -> BallPresses | None:
    folder = calib_dir(sensor)
    if folder is None:
        return None
    with np.load(folder / "dataPack.npz") as pack:
        return BallPresses(sensor, pack["imgs"][..., ::-1].copy(), pack["f0"][..., ::-1].copy(),
                           pack["touch_center"].astype(np.float64), pack["touch_radius"].astype(np.float64))


def resized(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """The frame as a sensor of `size` (w, h) would give it (area averaging)."""
    if image.shape[1] == size[0] and image.shape[0] == size[1]:
        return image
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


def far_field(presses: BallPresses, i: int) -> np.ndarray:
    """Press i's frame blended into f0 toward the press: f0 within 2.5 radii, the real frame beyond 4.

    What remains is how that real frame differs from f0 away from the press: the sensor's own drift between
    the two captures (an LED corner, gel streaks), which no verdict may call contact. The blend is wide so
    that it adds no edge of its own to that drift.
    """
    h, w = presses.background_rgb.shape[:2]
    dx2 = (np.arange(w, dtype=np.float32) - np.float32(presses.centres_px[i, 0])) ** 2
    dy2 = (np.arange(h, dtype=np.float32) - np.float32(presses.centres_px[i, 1])) ** 2
    rho = np.sqrt(dy2[:, None] + dx2[None, :])
    inner, outer = (k * presses.radii_px[i] for k in FAR_FROM_PRESS)
    weight = np.clip((rho - inner) / (outer - inner), 0.0, 1.0)[..., None]
    f0 = presses.background_rgb.astype(np.float32)
    blend = f0 + weight * (presses.frames_rgb[i].astype(np.float32) - f0)
    return np.clip(np.rint(blend, out=blend), 0, 255, out=blend).astype(np.uint8)


def drift_classes() -> list[tuple[str, Drift]]:
    """Each drift class of issue 12 at its extremes: what a real sensor shows between background and grasp."""
    out: list[tuple[str, Drift]] = []
    out += [(f"brightness {b:+d}", Drift(brightness=b)) for b in (-10, 10)]
    out += [(f"gain {g:.2f}", Drift(gain=g)) for g in (0.92, 1.08)]
    for k, colour in enumerate("RGB"):
        for level in (-8, 8):
            led = [0.0, 0.0, 0.0]
            led[k] = level
            out.append((f"LED {colour} {level:+d}", Drift(led_rgb=tuple(led))))
    out.append(("LEDs +8/-8/+8", Drift(led_rgb=(8.0, -8.0, 8.0))))
    out += [(f"vignetting {v:+.0%}", Drift(vignetting=v)) for v in (-0.05, 0.05)]
    out.append(("noise 3", Drift(noise_sigma=3.0)))
    for shift in ((2.0, 0.0), (0.0, -2.0), (1.41, 1.41), (-1.3, 0.7), (0.5, -0.3)):
        out.append((f"shift {shift}", Drift(shift_px=shift)))
    out += [(f"JPEG {q}", Drift(jpeg_quality=q)) for q in (50, 75)]
    return out


def combined_drift(rng: np.random.Generator, extreme: bool = False) -> Drift:
    """All classes at once: random within the bounds, or (`extreme`) each at a bound with a random sign."""
    u = rng.uniform(-1.0, 1.0, size=8)
    if extreme:
        u[:6] = np.sign(u[:6])
    return Drift(brightness=10.0 * u[0], gain=1.0 + 0.08 * u[1], led_rgb=tuple(float(v) for v in 8.0 * u[2:5]),
                 vignetting=0.05 * u[5], noise_sigma=float(rng.uniform(1.0, 3.0)),
                 shift_px=(float(2.0 * u[6] / np.sqrt(2)), float(2.0 * u[7] / np.sqrt(2))),
                 jpeg_quality=int(rng.choice([50, 75])) if rng.uniform() < 0.5 else None)


@dataclass(frozen=True)
class VerdictCase:
    name: str
    frame_rgb: np.ndarray
    contact: bool  # the truth


def verdict_cases(presses: BallPresses, size: tuple[int, int], seed: int = 0) -> tuple[np.ndarray, list[VerdictCase]]:
    """(background, cases) at `size` (w, h): every press (as it is, and under a combined drift) is a contact;
    f0 under every drift class and eight combinations, and every press frame's far field under a combined
    drift, is not. Noise σ 1.5 (a sensor's own) is on every drifted frame that has no noise class of its own."""
    from clothcli.sim.drift import apply_drift

    rng = np.random.default_rng([seed, len(presses), size[0]])
    background = resized(presses.background_rgb, size)
    cases = [VerdictCase(f"press {i}", resized(presses.frames_rgb[i], size), True) for i in range(len(presses))]
    for i in range(len(presses)):
        drifted = apply_drift(resized(presses.frames_rgb[i], size), combined_drift(rng), rng)
        cases.append(VerdictCase(f"press {i} + drift", drifted, True))
    for name, drift in drift_classes():
        if not drift.noise_sigma:
            drift = Drift(**{**drift.__dict__, "noise_sigma": 1.5})
        cases.append(VerdictCase(f"f0, {name}", apply_drift(background, drift, rng), False))
    for j in range(8):
        drifted = apply_drift(background, combined_drift(rng, extreme=j % 2 == 0), rng)
        cases.append(VerdictCase(f"f0, combined drift {j}", drifted, False))
    for i in range(len(presses)):
        cases.append(VerdictCase(f"far field of press {i} + drift",
                                 apply_drift(resized(far_field(presses, i), size), combined_drift(rng), rng), False))
    return background, cases

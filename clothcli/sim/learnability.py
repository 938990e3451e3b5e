"""Is textile type learnable from the rendered frames, and is it trivially so? A small, seeded study.

A softmax regression on the radial power spectrum of the max-contact frame is trained on some garments of
each textile (several presses each) and tested on other presses of the same garments ("seen") and on
garments it never saw ("unseen"). Far above chance on seen garments says the texture physics carries the
textile; clearly lower on unseen ones says garments of one textile differ (as two real denims do), so a
model cannot succeed by recognising a textile constant. The presses go through the real press geometry
and renderer; only the grip itself is drawn here (a held fold at the force limit) rather than simulated.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from clothcli.sim.garments import Garment, generate_garment
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.physics import GripOutcome, force_law
from clothcli.sim.press import build_press
from clothcli.sim.sensors import SimSensor, sensor_spec

STUDY_STREAM = 0x57D
SPECTRUM_BINS = 40
FORCE_LIMIT_N = 20.0


def held_fold(garment: Garment, rng: np.random.Generator) -> GripOutcome:
    """A fold held at the force limit, with the engagement and fold direction a random grasp would give."""
    forces, compression = force_law(garment.thickness_mm, garment.compliance, FORCE_LIMIT_N)
    return GripOutcome(kind="hold", engagement_mm=float(rng.uniform(6.0, 14.0)), fold_width_mm=10.0,
                       angle_to_fold_rad=float(rng.uniform(0.0, 0.5)),
                       fold_direction_rad=float(rng.uniform(0, math.pi)), fold_height_mm=15.0,
                       contact_width_mm=2.0 * garment.thickness_mm + 0.2, slip_force_n=math.inf,
                       hold_probability=1.0, force_grid_n=forces, compression_grid_mm=compression)


def max_contact_frame(garment: Garment, sensor: SimSensor, rng: np.random.Generator) -> np.ndarray:
    optics = sensor.optics
    press = build_press(garment, held_fold(garment, rng), optics.dome_mm, optics.mm_per_px, rng)
    return sensor.render(press.indentation(FORCE_LIMIT_N), press.shear_dir, press.shear_gain_mm, rng)


def radial_spectrum(frame_rgb: np.ndarray, background_rgb: np.ndarray, bins: int = SPECTRUM_BINS) -> np.ndarray:
    """Log power of the frame's change from its background in log-spaced rings of spatial frequency."""
    diff = (frame_rgb.astype(np.float32) - background_rgb.astype(np.float32)).mean(axis=2)
    h, w = diff.shape
    window = np.outer(np.hanning(h), np.hanning(w)).astype(np.float32)
    power = np.abs(np.fft.rfft2((diff - diff.mean()) * window)) ** 2
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    radius = np.hypot(fy, fx)  # cycles per pixel, up to ~0.7
    edges = np.geomspace(2.0 / max(h, w), 0.5, bins + 1)
    ring = np.digitize(radius, edges) - 1
    valid = (ring >= 0) & (ring < bins)
    total = np.bincount(ring[valid], weights=power[valid], minlength=bins)
    count = np.bincount(ring[valid], minlength=bins)
    return np.log10(total / np.maximum(count, 1) + 1e-6).astype(np.float32)


def spectrum_features(frame_rgb: np.ndarray, background_rgb: np.ndarray) -> np.ndarray:
    """The spectrum's shape (log power relative to its mean: how big the contact is drops out) and its level."""
    spectrum = radial_spectrum(frame_rgb, background_rgb)
    level = spectrum.mean()
    return np.append(spectrum - level, level)


def fit_softmax(x: np.ndarray, y: np.ndarray, n_classes: int, l2: float = 1e-2, steps: int = 600,
                lr: float = 0.5) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Multinomial logistic regression by full-batch gradient descent on standardised features."""
    mean, std = x.mean(0), x.std(0) + 1e-6
    z = (x - mean) / std
    weights = np.zeros((z.shape[1], n_classes))
    bias = np.zeros(n_classes)
    onehot = np.eye(n_classes)[y]
    for _ in range(steps):
        logits = z @ weights + bias
        logits -= logits.max(1, keepdims=True)
        p = np.exp(logits)
        p /= p.sum(1, keepdims=True)
        grad = (p - onehot) / len(y)
        weights -= lr * (z.T @ grad + l2 * weights)
        bias -= lr * grad.sum(0)
    return weights, bias, mean, std


def predict(model: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], x: np.ndarray) -> np.ndarray:
    weights, bias, mean, std = model
    return np.argmax(((x - mean) / std) @ weights + bias, axis=1)


@dataclass(frozen=True)
class StudyResult:
    textiles: tuple[str, ...]
    seen_accuracy: float  # held-out presses of training garments
    unseen_accuracy: float  # garments never trained on
    chance: float
    n_train: int
    n_seen_test: int
    n_unseen_test: int


def garments_by_textile(seed: int, textiles: tuple[str, ...], per_textile: int, pool: int = 400) -> dict[str, list]:
    found: dict[str, list[Garment]] = defaultdict(list)
    for garment_id in range(pool):
        garment = generate_garment(seed, garment_id)
        if garment.textile in textiles and len(found[garment.textile]) < per_textile:
            found[garment.textile].append(garment)
    return found


def textile_study(textiles: tuple[str, ...], seen_per_textile: int = 3, unseen_per_textile: int = 2,
                  presses_per_garment: int = 8, train_presses: int = 5, width: int = 320, height: int = 240,
                  seed: int = 0, sensor_index: int = 0) -> StudyResult:
    """Train on `train_presses` presses of the seen garments; test on their other presses and on unseen garments."""
    sensor = SimSensor(sensor_spec(sensor_index), OpticalModel(load_calibration(), width, height))
    garments = garments_by_textile(seed, textiles, seen_per_textile + unseen_per_textile)
    sets: dict[str, tuple[list, list]] = {"train": ([], []), "seen": ([], []), "unseen": ([], [])}
    for label, textile in enumerate(textiles):
        for rank, garment in enumerate(garments[textile]):
            rng = np.random.default_rng([seed, STUDY_STREAM, garment.garment_id])
            background = sensor.blank(rng)
            for press in range(presses_per_garment):
                if rank >= seen_per_textile:
                    split = "unseen"
                else:
                    split = "train" if press < train_presses else "seen"
                feats = spectrum_features(max_contact_frame(garment, sensor, rng), background)
                sets[split][0].append(feats)
                sets[split][1].append(label)
    x_train, y_train = (np.asarray(v) for v in sets["train"])
    model = fit_softmax(x_train, y_train, len(textiles))

    def accuracy(split: str) -> float:
        x, y = (np.asarray(v) for v in sets[split])
        return float((predict(model, x) == y).mean()) if len(y) else math.nan

    return StudyResult(tuple(textiles), accuracy("seen"), accuracy("unseen"), 1.0 / len(textiles),
                       len(sets["train"][1]), len(sets["seen"][1]), len(sets["unseen"][1]))


"""Contact on GelSight frames, judged against the sensor's own no-contact background frame.

Pure functions. A real sensor drifts between the background frame and the grasp (LED warm-up, auto-exposure,
the light guide heating): brightness, gain, each LED's colour and the vignetting change smoothly over the
image, the mount may shift it by a pixel or two, and a compressed stream adds JPEG artefacts. None of that is
touch, so the measure takes it out before it scores anything (WHY each step: README, "The contact verdict"):

1. both images are block-averaged to about ANALYSIS_WIDTH_PX wide: 640x480 and 160x120 frames get the same
   measure, noise and JPEG blocks average out, and a small press stays several pixels wide;
2. the frame's shift against the background is measured (phase correlation) and the background moved by it;
3. per colour channel, the drift model `frame ≈ background × gain(x, y) + offset` is fitted, the gain a smooth
   field (bilinear over a GAIN_GRID x GAIN_GRID control grid: global gain, vignetting, an LED that warms up
   more than the others), the offset the brightness and that LED's drift. The fit is robust (iteratively
   reweighted least squares with Tukey's biweight, started from "no change, median offset"): touched pixels,
   which a smooth field cannot explain, get no weight;
4. what the model leaves, less what a quarter-pixel misalignment explains next to an edge or a marker, relative
   to the locally blurred background (a dim sensor's press counts like a bright one's), max over the channels
   and median-filtered, is "touched" above PIXEL_THRESHOLD; a frame's score is its touched share of the sensor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

VERDICT_VERSION = 2  # 1: raw relative difference at a fixed 1/4 scale; 2: drift-robust (this module)
ANALYSIS_WIDTH_PX = 160  # frames are block-averaged to about this width before they are compared
FIT_WIDTH_PX = 32  # the photometric model is fitted on block means at about this width
SHIFT_TOLERANCE_PX = 2.0  # image shift between background and frame that is measured and undone, frame pixels
SUBPIXEL_TOLERANCE_PX = 0.25  # misalignment left after that (analysis pixels), tolerated next to edges
PIXEL_THRESHOLD = 0.10  # relative intensity change (after the drift is removed) counted as "touched"
AREA_THRESHOLD = 0.015  # touched share of the sensor that makes a frame a contact frame
UNTOUCHED_SHARE = AREA_THRESHOLD / 3  # a first frame touched less than this carries the video's drift alone
DEFAULT_PIXEL_THRESHOLD, DEFAULT_AREA_THRESHOLD = PIXEL_THRESHOLD, AREA_THRESHOLD  # names of version 1
FIT_ITERATIONS = 4
GAIN_GRID = 4  # control points per side of the smooth per-channel gain field
TUKEY_C = 4.685  # biweight constant (95 % efficiency on Gaussian residuals)
MIN_SCALE_LEVELS = 1.5  # floor of the residual scale: below it the fit would chase quantisation noise
GAIN_BOUNDS = (0.6, 1.6)  # a fitted gain outside this is not drift: the model falls back to no change
OFFSET_BOUND_LEVELS = 40.0


@dataclass(frozen=True)
class ContactVerdict:
    contact: bool
    score: float  # the largest touched share over the frames (0..1)
    max_contact_index: int  # frame with the largest touched share; -1 for an empty video
    frame_scores: np.ndarray  # touched share per frame


def analysis_factor(width_px: int, downscale: int | None = None) -> int:
    """Block size that brings a frame `width_px` wide to about ANALYSIS_WIDTH_PX (at least 1)."""
    if downscale is not None:
        return max(int(downscale), 1)
    return max(int(round(width_px / ANALYSIS_WIDTH_PX)), 1)


def _blocks(image: np.ndarray, factor: int) -> np.ndarray:
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[..., None]
    if factor > 1:
        h, w = img.shape[:2]
        img = cv2.resize(img, (max(w // factor, 1), max(h // factor, 1)), interpolation=cv2.INTER_AREA)
        if img.ndim == 2:
            img = img[..., None]
    return img.astype(np.float32)


class Reference:
    """The background prepared once for scoring many frames against it (analysis grid, fit design)."""

    def __init__(self, background: np.ndarray, downscale: int | None = None):
        background = np.asarray(background)
        self.factor = analysis_factor(background.shape[1], downscale)
        self.shape_full = background.shape[:2]
        self.image = _blocks(background, self.factor)  # (h, w, c) float32
        h, w, c = self.image.shape
        self.max_shift = SHIFT_TOLERANCE_PX / self.factor + 0.5  # analysis pixels
        self.window = cv2.createHanningWindow((w, h), cv2.CV_32F)
        self.gray = self.image.mean(axis=2)
        self.scale = cv2.GaussianBlur(self.image, (0, 0), 3.0).reshape(h, w, c) + 8.0
        self.slack = SUBPIXEL_TOLERANCE_PX * np.dstack([_gradient(self.image[..., k]) for k in range(c)])
        self.fit_factor = max(int(round(w / FIT_WIDTH_PX)), 1)
        fit_shape = _blocks(self.image, self.fit_factor).shape[:2]
        self.fit_terms = _position_terms(fit_shape)  # gain-field weights on the fit grid ...
        self.hat_rows, self.hat_cols = _hats(h), _hats(w)  # ... and, separably, on the analysis grid

    def shift(self, frame_blocks: np.ndarray) -> tuple[float, float]:
        """The frame's (x, y) shift against the background, analysis pixels (phase correlation; 0 if implausible)."""
        (dx, dy), response = cv2.phaseCorrelate(self.gray, frame_blocks.mean(axis=2), self.window)
        if response < 0.05 or math.hypot(dx, dy) > self.max_shift:
            return 0.0, 0.0
        return float(dx), float(dy)

    def aligned(self, shift: tuple[float, float]) -> np.ndarray:
        """The background moved by `shift` (bilinear, edges replicated)."""
        if not any(shift):
            return self.image
        h, w = self.image.shape[:2]
        moved = cv2.warpAffine(self.image, np.float32([[1, 0, shift[0]], [0, 1, shift[1]]]), (w, h),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        return moved.reshape(self.image.shape)

    def model(self, background: np.ndarray, frame_blocks: np.ndarray) -> DriftModel:
        """The drift that carries the background onto the frame: a smooth gain field and an offset per channel."""
        fit_bg = _blocks(background, self.fit_factor)
        fit_frame = _blocks(frame_blocks, self.fit_factor)
        c = fit_bg.shape[2]
        coef, ok = _robust_fit(fit_bg.reshape(-1, c).T, fit_frame.reshape(-1, c).T, self.fit_terms)
        grid = coef[:, :-1].reshape(c, GAIN_GRID, GAIN_GRID)  # (c, control rows, control columns)
        gains = np.einsum("yj,cji,xi->yxc", self.hat_rows, grid, self.hat_cols, optimize=True)
        gains = gains.astype(np.float32).reshape(-1, c)
        plausible = ok & (gains.min(axis=0) >= GAIN_BOUNDS[0]) & (gains.max(axis=0) <= GAIN_BOUNDS[1])
        plausible &= np.abs(coef[:, -1]) <= OFFSET_BOUND_LEVELS
        gains[:, ~plausible] = 1.0  # not a drift this model knows: judge against the background as it is
        offsets = np.where(plausible, coef[:, -1], 0.0).astype(np.float32)
        return DriftModel(gains.reshape(self.image.shape), offsets)

    def measure(self, frame: np.ndarray, base: DriftModel | None = None) -> tuple[np.ndarray, DriftModel]:
        """(relative change of each analysis pixel once drift and shift are removed, max over the channels;
        the drift model used: `base` where given, else the one fitted to this frame)."""
        f = _blocks(frame, self.factor)
        if f.shape != self.image.shape:
            raise ValueError(f"frame {np.asarray(frame).shape} does not match the background {self.shape_full}")
        background = self.aligned(self.shift(f))
        drift = self.model(background, f) if base is None else base
        expected = background * drift.gains + drift.offsets
        # less what a residual misalignment of SUBPIXEL_TOLERANCE_PX explains next to an edge or a marker
        excess = np.abs(f - expected) - self.slack * drift.gains
        rel = (excess / (self.scale * drift.gains)).max(axis=2)
        return cv2.medianBlur(np.maximum(rel, 0.0).astype(np.float32), 3), drift

    def change(self, frame: np.ndarray, base: DriftModel | None = None) -> np.ndarray:
        return self.measure(frame, base)[0]

    def score(self, frame: np.ndarray, pixel_threshold: float = PIXEL_THRESHOLD,
              base: DriftModel | None = None) -> float:
        return float((self.change(frame, base) > pixel_threshold).mean())


@dataclass(frozen=True)
class DriftModel:
    gains: np.ndarray  # (h, w, c) float32 on the analysis grid
    offsets: np.ndarray  # (c,) float32, levels


def _gradient(channel: np.ndarray) -> np.ndarray:
    """|∇| of one channel, levels per analysis pixel (central differences)."""
    gx = cv2.Sobel(channel, cv2.CV_32F, 1, 0, ksize=3, scale=0.125)
    gy = cv2.Sobel(channel, cv2.CV_32F, 0, 1, ksize=3, scale=0.125)
    return np.sqrt(gx * gx + gy * gy)


def _hats(size: int) -> np.ndarray:
    """(size, GAIN_GRID) bilinear weights of GAIN_GRID control points spread over `size` pixels (rows sum to 1)."""
    t = (np.arange(size) + 0.5) / size * (GAIN_GRID - 1)
    return np.stack([np.maximum(1.0 - np.abs(t - i), 0.0) for i in range(GAIN_GRID)], axis=1)


def _position_terms(shape: tuple[int, int]) -> np.ndarray:
    """(h*w, GAIN_GRID²) weights of the control grid at each pixel (row-major: index j*GAIN_GRID + i)."""
    hy, hx = _hats(shape[0]), _hats(shape[1])
    return (hy[:, None, :, None] * hx[None, :, None, :]).reshape(shape[0] * shape[1], -1)


def _robust_fit(bg: np.ndarray, frame: np.ndarray, terms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per channel (rows of bg, frame: (c, n)), coefficients (gain field…, offset) of frame ≈ bg·(terms @ g) + o
    by IRLS with Tukey's biweight; and whether the fit stood (False: most of the frame unexplained).

    It starts from "no gain change, median offset" (robust to a contact over almost half of the sensor), so
    the first weights already ignore the touched pixels instead of a least-squares compromise with them; the
    ridge toward "no change" keeps a control point whose cell is all contact at gain 1.
    """
    c, n = bg.shape
    design = np.concatenate([terms[None] * bg[..., None], np.ones((c, n, 1))], axis=2)  # (c, n, k)
    target = frame.astype(np.float64)
    k = design.shape[2]
    design_t = design.transpose(0, 2, 1)
    coef = np.ones((c, k))  # the weights of a gain field sum to 1: a field of 1 everywhere
    coef[:, -1] = np.median(target - bg, axis=1)
    prior = coef.copy()
    prior[:, -1] = 0.0
    ridge = 1e-3 * (design**2).sum(axis=1)  # (c, k): per column, so no term is favoured by its units
    ok = np.ones(c, bool)
    quarter = n // 4
    for _ in range(FIT_ITERATIONS):
        residual = target - (design @ coef[..., None])[..., 0]
        # noise scale from the best quarter of the residuals: a contact may cover most of the rest
        scale = np.maximum(np.partition(np.abs(residual), quarter, axis=1)[:, quarter] / 0.3186, MIN_SCALE_LEVELS)
        u = residual / (TUKEY_C * scale[:, None])
        weights = np.where(np.abs(u) < 1.0, (1.0 - u * u) ** 2, 0.0)
        ok &= weights.sum(axis=1) >= 0.2 * n
        wd = design * weights[..., None]
        lhs = design_t @ wd + ridge[:, :, None] * np.eye(k)
        rhs = (wd.transpose(0, 2, 1) @ target[..., None])[..., 0] + ridge * prior
        coef = np.linalg.solve(lhs, rhs[..., None])[..., 0]
    return coef, ok


def contact_map(frame: np.ndarray, background: np.ndarray, downscale: int | None = None,
                first_frame: np.ndarray | None = None) -> np.ndarray:
    """Relative change of each analysis pixel against the background once drift is removed (max over channels).

    Given the video's `first_frame`, the drift is taken from it as `judge_contact` does (when it is untouched),
    so the map is exactly the measure behind the verdict; without it the frame's own drift is fitted.
    """
    reference = Reference(background, downscale)
    base = None if first_frame is None else _first_frame(reference, first_frame, PIXEL_THRESHOLD)[1]
    return reference.change(frame, base)


def _first_frame(reference: Reference, first_frame: np.ndarray,
                 pixel_threshold: float) -> tuple[float, DriftModel | None]:
    """(the first frame's score, its drift model if it is untouched, else None: each frame gets its own fit)."""
    change, drift = reference.measure(first_frame)
    score = float((change > pixel_threshold).mean())
    return score, (drift if score < UNTOUCHED_SHARE else None)


def frame_contact_score(frame: np.ndarray, background: np.ndarray, downscale: int | None = None,
                        pixel_threshold: float = PIXEL_THRESHOLD) -> float:
    """The share of the sensor area whose intensity changed by more than `pixel_threshold`, drift removed."""
    return Reference(background, downscale).score(frame, pixel_threshold)


def judge_contact(frames: np.ndarray, background: np.ndarray, downscale: int | None = None,
                  pixel_threshold: float = PIXEL_THRESHOLD,
                  area_threshold: float = AREA_THRESHOLD) -> ContactVerdict:
    """The automatic verdict of an iteration: did any frame touch a large enough area?"""
    if len(frames) == 0:
        return ContactVerdict(False, 0.0, -1, np.zeros(0, np.float32))
    reference = Reference(background, downscale)
    # The closure's first frame has the drift of the whole grasp (a closure lasts a second or two); untouched, it
    # shows that drift alone, so the later frames are judged with its drift model: a broad, smooth press cannot
    # then pass for drift. A video that starts in contact has each frame's drift fitted on its own.
    first_score, base = _first_frame(reference, frames[0], pixel_threshold)
    scores = np.array([first_score] + [reference.score(f, pixel_threshold, base) for f in frames[1:]],
                      dtype=np.float32)
    best = float(scores.max())
    # latest frame among the (near-)maximal ones: the force keeps rising until the gripper stops
    index = int(np.flatnonzero(scores >= best - 1e-6)[-1])
    return ContactVerdict(best >= area_threshold, best, index, scores)


def stored_verdict(verdict: ContactVerdict | None) -> dict:
    """The per-frame measure a recording stores (IterationRecord fields), so training never re-scans it."""
    if verdict is None:
        return {}
    return {"frame_scores": np.asarray(verdict.frame_scores, np.float32), "verdict_version": VERDICT_VERSION,
            "max_contact_index": int(verdict.max_contact_index)}

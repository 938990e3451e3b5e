"""Inference: a trained model on one iteration file, a session folder, or a GelSight video.

Library entry points (used by the closed-loop explorer):
- `load_model(path, schema)` → `LoadedModel`, refusing a model trained under another schema;
- `predict_frames(model, frames, background)` → `Prediction` (every property's class and probability,
  plus the paper's re-trial verdict: confident when the washing method's top probability ≥ 0.75);
- `score_patches(model, patches)` → grip-success probability of each depth patch (the depth network).

A session's iterations combine by the normalised product of their probabilities (independent touches
of the same garment: Bayes with a flat prior); `combine(..., method="mean")` averages instead.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from clothcli.errors import ModelError, RecordingError
from clothcli.learn.calibration import discounted, given_good_grip, temperatures_of
from clothcli.learn.checkpoint import check_schema, load_checkpoint, model_from_checkpoint, resolve_model_path
from clothcli.learn.grip_judge import gel_deposit, judge_features, judge_markers, p_good
from clothcli.learn.models import DEPTH_HEAD, GRIP_HEAD
from clothcli.learn.options import GRIP_CLASSES, LEGACY_MARKERS
from clothcli.learn.preprocess import depth_input, markers_of, tactile_difference, tactile_frame, tactile_input
from clothcli.perception.contact import VERDICT_VERSION, judge_contact
from clothcli.perception.frames import sequence_indices
from clothcli.schema import Schema, load_schema
from clothcli.store.recording import RawChunks, attr_text, iteration_filename, open_iteration, stored_contact
from clothcli.store.video import decode_video_rgb, read_image_rgb

CONFIDENCE_PROPERTY = "washing_method"
CONFIDENCE_THRESHOLD = 0.75
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv")


@dataclass
class LoadedModel:
    model: torch.nn.Module
    network: str
    arch: str
    input_hw: tuple[int, int]
    keys: list[str]
    schema: Schema
    path: str
    temperatures: dict[str, float] = field(default_factory=dict)  # per head, fitted on validation (calibration.py)
    grip_judge: dict | None = None  # P(good data) from the imprint's statistics (grip_judge.py), in place of the head
    markers: str = LEGACY_MARKERS  # tactile: the printed dots removed ("remove") or kept, as the model was trained


@dataclass
class PropertyPrediction:
    key: str
    name: str
    class_index: int
    class_name: str
    probability: float
    probabilities: list[float]


@dataclass
class Prediction:
    source: str
    properties: list[PropertyPrediction]
    contact: bool | None = None  # the automatic contact verdict of the frames (None for a combined prediction)
    max_contact_index: int | None = None
    n_frames: int = 0
    combined_from: int = 0
    grip_quality: float | None = None  # P(the touch gave good data), a model with the grip-quality head only
    gel_deposit: float | None = None  # the gel check: share of the background darker than the gel's usual one
    confident: bool | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        top = next((p for p in self.properties if p.key == CONFIDENCE_PROPERTY), None)
        if top is None:
            self.confident = None
            return
        sure = top.probability if self.grip_quality is None else discounted(top.probability, len(top.probabilities),
                                                                             self.grip_quality)
        self.confident = bool(sure >= CONFIDENCE_THRESHOLD)

    def probabilities(self) -> dict[str, np.ndarray]:
        """Every head's class probabilities, the grip-quality head's (poor, good) included where there is one."""
        probs = {p.key: np.asarray(p.probabilities, np.float64) for p in self.properties}
        if self.grip_quality is not None:
            probs[GRIP_HEAD] = np.array([1.0 - self.grip_quality, self.grip_quality])
        return probs

    def get(self, key: str) -> PropertyPrediction:
        return next(p for p in self.properties if p.key == key)

    def to_dict(self) -> dict:
        return asdict(self)


def load_model(path: str | Path, schema: Schema | None = None) -> LoadedModel:
    p = resolve_model_path(path)
    doc = load_checkpoint(p)
    schema = schema or load_schema()
    check_schema(doc, schema, p)
    return LoadedModel(model_from_checkpoint(doc), doc["network"], doc["arch"], tuple(doc["input_hw"]),
                       list(doc["head_keys"]), schema, str(p), temperatures_of(doc), doc.get("grip_judge"),
                       markers_of(doc))


def _to_prediction(model: LoadedModel, probs: dict[str, np.ndarray], source: str, **extra) -> Prediction:
    props = []
    if GRIP_HEAD in probs:
        extra["grip_quality"] = float(np.asarray(probs[GRIP_HEAD])[1])
    for key in model.keys:
        if key == GRIP_HEAD:
            continue
        p = np.asarray(probs[key], np.float64)
        best = int(p.argmax())
        if key == DEPTH_HEAD:
            name, class_name = "Grip success", GRIP_CLASSES[best]
        else:
            prop = model.schema.get(key)
            name, class_name = prop.name, prop.classes[best].name
        props.append(PropertyPrediction(key, name, best, class_name, float(p[best]), [float(v) for v in p]))
    return Prediction(source, props, **extra)


@torch.no_grad()
def _forward(model: LoadedModel, x: np.ndarray) -> dict[str, np.ndarray]:
    out = model.model(torch.from_numpy(np.ascontiguousarray(x, np.float32)))
    return {k: torch.softmax(v.float() / float(model.temperatures.get(k, 1.0)), 1).numpy() for k, v in out.items()}


def predict_frames(model: LoadedModel, frames: np.ndarray, background: np.ndarray, source: str = "frames",
                   sensor_id: str | None = None) -> Prediction:
    """A GelSight video (T, H, W, 3) uint8 and its no-contact background → the tactile prediction; `sensor_id`
    (the gel's) lets the grip judge check the background against that gel's usual one."""
    if model.network == "depth":
        raise ModelError(f"{model.path} is a depth (grip-success) model; tactile prediction needs a tactile "
                         "or video model")
    frames = np.asarray(frames)
    if frames.ndim != 4 or len(frames) == 0:
        raise RecordingError(f"{source}: no GelSight frames to predict from")
    if np.asarray(background).shape != frames.shape[1:]:
        raise RecordingError(f"{source}: background is {np.asarray(background).shape[:2]}, frames are "
                             f"{frames.shape[1:3]}; they must come from the same sensor")
    verdict = judge_contact(frames, background)
    return _predict_chosen(model, frames.__getitem__, background, source, verdict.contact,
                           max(verdict.max_contact_index, 0), verdict.frame_scores, sensor_id)


def _network_input(model: LoadedModel, frame_at, index: int, n_frames: int, background: np.ndarray) -> np.ndarray:
    """The batch of one the network reads: the max-contact frame, or the video network's 9 frames ending
    there. `frame_at(i)` gives recorded frame i (it may reuse one buffer: each frame is resized before the next
    is read); only these frames are read, and one the sequence repeats (an early peak repeats frame 0) once.
    `background` as recorded. The same values as `tactile_sequence` / `tactile_input` of the chosen frames."""
    def frame(i: int) -> np.ndarray:
        return tactile_frame(frame_at(i), model.input_hw, model.markers)

    small_background = tactile_frame(background, model.input_hw, model.markers)
    if model.network != "video":
        return tactile_difference(frame(index), small_background)[None]
    unique, where = np.unique(sequence_indices(index, n_frames), return_inverse=True)
    return np.stack([tactile_difference(frame(int(i)), small_background) for i in unique])[where][None]


def _predict_chosen(model: LoadedModel, frame_at, background: np.ndarray, source: str, contact: bool, index: int,
                    frame_scores: np.ndarray, sensor_id: str | None = None) -> Prediction:
    """The network on the frames it reads (the max-contact frame, or the 9 of the video network); the grip judge
    reads `frame_scores` (the contact verdict's touched share per frame) and checks the background against the
    reference it holds for `sensor_id`."""
    n_frames = len(frame_scores)
    x = _network_input(model, frame_at, index, n_frames, background)
    probs = {k: v[0] for k, v in _forward(model, x).items()}
    deposit = None
    if model.grip_judge is not None and GRIP_HEAD in probs:  # the max-contact frame: the video's last
        deposit = gel_deposit(model.grip_judge, background, sensor_id)
        seen = x[0, -1] if x.ndim == 5 else x[0]
        markers = judge_markers(model.grip_judge, model.markers)
        if markers != model.markers:  # the max-contact frame as the judge reads it
            seen = tactile_input(frame_at(index), background, model.input_hw, markers)
        features = judge_features(seen, frame_scores, index, deposit)
        good = float(p_good(model.grip_judge, features))
        probs[GRIP_HEAD] = np.array([1.0 - good, good])
    return _to_prediction(model, probs, source, contact=contact, max_contact_index=index, n_frames=n_frames,
                          gel_deposit=deposit)


def predict_record(model: LoadedModel, rec, source: str) -> Prediction:
    """A record in memory (e.g. an exploration trial just recorded): its stored max-contact frame when the
    current verdict computed it, else the frames are judged here."""
    stale = (rec.verdict_version != VERDICT_VERSION or rec.frame_scores is None or rec.max_contact_index < 0
             or rec.n_frames == 0)
    if stale or model.network == "depth":  # (a depth model: predict_frames says so in one line)
        return predict_frames(model, rec.frames_rgb, rec.background_rgb, source, rec.sensor_id)
    return _predict_chosen(model, rec.frames_rgb.__getitem__, rec.background_rgb, source, bool(rec.contact),
                           rec.max_contact_index, np.asarray(rec.frame_scores), rec.sensor_id)


def score_patches(model: LoadedModel, patches: list[np.ndarray] | np.ndarray) -> np.ndarray:
    """Depth patches (N, P, P) heights in metres, NaN unknown → P(grip succeeds), shape (N,)."""
    if model.network != "depth":
        raise ModelError(f"{model.path} is a {model.network} model; scoring grip points needs a depth model")
    if len(patches) == 0:
        return np.zeros(0, np.float32)
    x = np.stack([depth_input(p, model.input_hw[0]) for p in patches])
    return _forward(model, x)[DEPTH_HEAD][:, 1].astype(np.float32)


def predict_iteration(model: LoadedModel, path: str | Path) -> Prediction:
    h5 = open_iteration(path)
    try:
        if model.network == "depth":
            p = float(score_patches(model, [h5["depth/patch_m"][()]])[0])
            return _to_prediction(model, {DEPTH_HEAD: np.array([1 - p, p])}, str(path))
        stored = stored_contact(h5)
        sensor_id = attr_text(h5["gelsight"].attrs["sensor_id"]) if "sensor_id" in h5["gelsight"].attrs else None
        if stored.verdict_version != VERDICT_VERSION or stored.max_contact_index < 0:
            return predict_frames(model, h5["gelsight/frames"][()], h5["gelsight/background"][()], str(path),
                                  sensor_id)
        # the recording carries the current verdict's per-frame measure: read only the frames the network uses
        if stored.n_frames <= 0:
            raise RecordingError(f"{path}: no GelSight frames to predict from")
        # raw chunk reads into one buffer, each checked against its Fletcher-32 sum (RawChunks.verified)
        raw = RawChunks.verified(h5)
        scratch = np.empty(raw.scratch_bytes, np.uint8)
        background = raw.background()  # its own array: the frames reuse `scratch`
        return _predict_chosen(model, lambda i: raw.frame(i, scratch), background, str(path),
                               bool(h5["verdict"].attrs["contact"]), stored.max_contact_index, stored.frame_scores,
                               sensor_id)
    except (KeyError, OSError) as exc:
        raise RecordingError(f"{path}: damaged recording ({exc})") from None
    finally:
        h5.close()


def read_video_rgb(path: str | Path) -> np.ndarray:
    return decode_video_rgb(path)[0]


def predict_video(model: LoadedModel, path: str | Path, background: str | Path | None = None) -> Prediction:
    """A GelSight video file; without `background`, its first frame is taken as the no-contact frame
    (a closure starts with the gel free)."""
    frames = read_video_rgb(path)
    bg = read_image_rgb(background) if background else frames[0]
    return predict_frames(model, frames, bg, str(path))


def combine(predictions: list[Prediction], model: LoadedModel, source: str, method: str = "product") -> Prediction:
    """One prediction from several iterations of a garment; iterations without contact are left out
    unless none had contact. With a grip-quality head each iteration's vote is discounted by it (as `--fuse`)."""
    used = [p for p in predictions if p.contact] or predictions
    each = [given_good_grip(p.probabilities(), GRIP_HEAD) for p in used]
    probs = {}
    for key in (k for k in model.keys if k != GRIP_HEAD):
        stack = np.array([p[key] for p in each], np.float64)
        if method == "mean":
            probs[key] = stack.mean(0)
        else:
            log = np.log(np.clip(stack, 1e-12, None)).sum(0)
            e = np.exp(log - log.max())
            probs[key] = e / e.sum()
    return _to_prediction(model, probs, source, combined_from=len(used))


def session_files(folder: Path) -> list[Path]:
    files = sorted(folder.glob("iter_*.h5"))
    if not files:
        raise RecordingError(f"{folder}: no iteration files ({iteration_filename(0)}, ...) in this folder")
    return files


@dataclass
class InferResult:
    source: str
    kind: str  # 'iteration', 'session', 'video'
    predictions: list[Prediction]
    combined: Prediction | None = None


def infer_path(model: LoadedModel, path: str | Path, background: str | Path | None = None,
               method: str = "product") -> InferResult:
    p = Path(path)
    if p.is_dir():
        preds = [predict_iteration(model, f) for f in session_files(p)]
        return InferResult(str(p), "session", preds, combine(preds, model, str(p), method))
    if p.suffix.lower() in VIDEO_SUFFIXES:
        if not p.exists():
            raise RecordingError(f"{p}: no such video")
        return InferResult(str(p), "video", [predict_video(model, p, background)])
    return InferResult(str(p), "iteration", [predict_iteration(model, p)])

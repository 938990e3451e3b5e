"""Writes a small copy of the ICRA18 dataset in exactly its published layout, with its known variants.

    cloth_metadata.json                  {cloth index: [11 ints]} in the dataset's label order
    train_metadata.json / test_metadata.json   (or train_data.json / test_data.json)
    Data/<cloth>/<trial>/GelSight_video.mp4    real mp4 (cv2.VideoWriter, 30 fps)
    Data/<cloth>/<trial>/background.png
    Data/<cloth>/<trial>/KinectFixed_<cloth>_<grasp>_<timestamp>.npz
        kinect_color, kinect_depth, Mat_K2W, fetch_points, fetch_ori

The Kinect depth is ray-cast from a tilted camera 1 m above a table with one ridge (a wrinkle), so the
grip point's world position and height are known and the importer's geometry can be checked against them.
Labels are chosen as schema NAMES and encoded with this file's own copy of the dataset's textile order
(the one in the issue), so a test compares the importer's table against an independent encoding.
Variants: which split-file names, a trial listed but without a folder, a corrupt mp4, a corrupt npz,
depth in float metres with world-frame grip points, and slipped trials (status -1).
"""

from __future__ import annotations

import json
import math
import tarfile
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

# the dataset's own textile order (issue #9), written out independently of clothcli's mapping table
DATASET_TEXTILE_ORDER = ["broadcloth", "cotton", "denim", "fleece", "hairy", "leather", "other", "polyester",
                         "suit", "wool", "corduroy", "crepe", "flannel", "garbardine", "knit", "net", "parka",
                         "satin", "velvet", "woven"]
# the dataset's label order → schema property keys
DATASET_LABEL_ORDER = ["fuzziness", "thickness", "smoothness", "woolen", "stretchiness", "durability", "softness",
                       "wind_proof", "season", "washing_method", "textile_type"]

DEPTH_SHAPE = (424, 512)
K_DEPTH = np.array([[365.5, 0.0, 254.9], [0.0, 365.5, 205.4], [0.0, 0.0, 1.0]])
# camera 1 m above the table, tilted 23.5 degrees (as hardware/sim.yaml), OpenCV camera axes
_TILT = math.radians(23.5)
T_CAM_TO_WORLD = np.array([
    [1.0, 0.0, 0.0, 0.0],
    [0.0, -math.cos(_TILT), math.sin(_TILT), -0.434812],
    [0.0, -math.sin(_TILT), -math.cos(_TILT), 1.0],
    [0.0, 0.0, 0.0, 1.0],
])
RIDGE_HEIGHT_M = 0.02
RIDGE_SIGMA_M = 0.012
GELSIGHT_SHAPE = (48, 64)
N_FRAMES = 12
FPS = 30.0
TIMESTAMP0 = 1506700000  # 2017-09-29, epoch seconds as in the file names


@dataclass(frozen=True)
class FixtureTrial:
    cloth: int
    trial: int
    status: int
    split: str
    broken: str = ""  # "", "missing_folder", "corrupt_mp4", "corrupt_npz"
    grip_world_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0


@dataclass
class Icra18Fixture:
    root: Path
    trials: list[FixtureTrial]
    labels: dict[int, dict[str, str]]  # cloth → {schema property key: expected schema class key}
    raw_labels: dict[int, list[int]] = field(default_factory=dict)

    @property
    def good(self) -> list[FixtureTrial]:
        return [t for t in self.trials if not t.broken]

    @property
    def broken(self) -> list[FixtureTrial]:
        return [t for t in self.trials if t.broken]


def ridge_height(x_m: np.ndarray, y_m: np.ndarray, ridge_x_m: float) -> np.ndarray:
    """A wrinkle along y at x = ridge_x_m on a flat table (z = 0)."""
    del y_m
    return RIDGE_HEIGHT_M * np.exp(-0.5 * ((x_m - ridge_x_m) / RIDGE_SIGMA_M) ** 2)


def render_depth_m(ridge_x_m: float) -> np.ndarray:
    """Ray-cast the table with its ridge: depth along the optical axis (m) per depth pixel."""
    h, w = DEPTH_SHAPE
    v, u = np.mgrid[0:h, 0:w]
    rays = (T_CAM_TO_WORLD[:3, :3] @ np.linalg.inv(K_DEPTH) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)]))
    c = T_CAM_TO_WORLD[:3, 3]
    s = (0.0 - c[2]) / rays[2]
    for _ in range(30):  # fixed point: the ray meets the height field where z = h(x, y)
        p = c[:, None] + rays * s
        s = (ridge_height(p[0], p[1], ridge_x_m) - c[2]) / rays[2]
    return s.reshape(h, w).astype(np.float64)


def project(point_m: np.ndarray) -> tuple[float, float]:
    """World point → depth pixel (u = column, v = row)."""
    R, c = T_CAM_TO_WORLD[:3, :3], T_CAM_TO_WORLD[:3, 3]
    p = R.T @ (np.asarray(point_m) - c)
    return float(K_DEPTH[0, 0] * p[0] / p[2] + K_DEPTH[0, 2]), float(K_DEPTH[1, 1] * p[1] / p[2] + K_DEPTH[1, 2])


def gelsight_frames(seed: int, slipped: bool) -> tuple[np.ndarray, np.ndarray]:
    """(background RGB, frames RGB): a textured press growing over the closure (shrinking if it slipped)."""
    rng = np.random.default_rng(seed)
    h, w = GELSIGHT_SHAPE
    yy, xx = np.mgrid[0:h, 0:w]
    background = np.stack([90 + 40 * xx / w, 100 + 30 * yy / h, np.full_like(xx, 120.0)], -1)
    texture = rng.uniform(-25, 25, (h, w, 1))
    frames = np.empty((N_FRAMES, h, w, 3), np.uint8)
    for t in range(N_FRAMES):
        grow = t / (N_FRAMES - 1)
        radius = min(h, w) * 0.4 * (grow if not slipped or t < N_FRAMES // 2 else 1 - grow)
        disc = ((yy - h / 2) ** 2 + (xx - w / 2) ** 2) < radius**2
        frames[t] = np.clip(background + disc[..., None] * (70.0 + texture), 0, 255).astype(np.uint8)
    return np.clip(background, 0, 255).astype(np.uint8), frames


def write_mp4(path: Path, frames_rgb: np.ndarray) -> None:
    h, w = frames_rgb.shape[1:3]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (w, h))
    if not writer.isOpened():
        raise RuntimeError("cv2 cannot write mp4 here")
    for f in frames_rgb:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()


def _pick_labels(rng: np.random.Generator, textile: str) -> tuple[list[int], dict[str, str]]:
    from clothcli.schema import load_schema

    schema = load_schema()
    raw, names = [], {}
    for key in DATASET_LABEL_ORDER:
        if key == "textile_type":
            raw.append(DATASET_TEXTILE_ORDER.index(textile))
            names[key] = textile
        else:
            prop = schema.get(key)
            index = int(rng.integers(prop.n_classes))
            raw.append(index)
            names[key] = prop.classes[index].key
    return raw, names


def _write_trial(folder: Path, t: FixtureTrial, seed: int, float_metres: bool) -> FixtureTrial:
    folder.mkdir(parents=True)
    rng = np.random.default_rng(seed)
    background, frames = gelsight_frames(seed, slipped=t.status == -1)
    cv2.imwrite(str(folder / "background.png"), cv2.cvtColor(background, cv2.COLOR_RGB2BGR))
    video = folder / "GelSight_video.mp4"
    write_mp4(video, frames)
    ridge_x = float(rng.uniform(-0.08, 0.08))
    grip = np.array([ridge_x, float(rng.uniform(-0.05, 0.05)), RIDGE_HEIGHT_M])
    depth_m = render_depth_m(ridge_x)
    yaw = float(rng.uniform(-1.5, 1.5))
    if float_metres:  # variant: depth in float metres, grip point already in the world frame
        depth, points, ori = depth_m.astype(np.float32), grip[None, :], np.array([yaw])
    else:  # the Kinect driver's uint16 millimetres, grip point as a depth pixel, yaw as a quaternion
        depth = np.round(depth_m * 1000).astype(np.uint16)
        depth[rng.random(depth.shape) < 0.01] = 0  # the Kinect's pinholes
        points = np.array([project(grip)])
        ori = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    color = rng.integers(0, 255, (*DEPTH_SHAPE, 3), dtype=np.uint8)
    npz = folder / f"KinectFixed_{t.cloth}_{t.trial}_{TIMESTAMP0 + 100 * t.cloth + t.trial}.npz"
    np.savez(npz, kinect_color=color, kinect_depth=depth, Mat_K2W=T_CAM_TO_WORLD, fetch_points=points,
             fetch_ori=ori)
    if t.broken == "corrupt_mp4":
        video.write_bytes(video.read_bytes()[: video.stat().st_size // 3])
    if t.broken == "corrupt_npz":
        npz.write_bytes(npz.read_bytes()[:200])
    return FixtureTrial(t.cloth, t.trial, t.status, t.split, t.broken, tuple(grip.tolist()), yaw)


def write_icra18_fixture(root: Path, naming: str = "metadata", train_cloths: tuple[int, ...] = (3, 7),
                         test_cloths: tuple[int, ...] = (12,), trials_per_cloth: int = 3,
                         broken: bool = True, seed: int = 0) -> Icra18Fixture:
    """The dataset tree under `root`. `naming`: "metadata" (train_metadata.json) or "data" (train_data.json).

    With `broken`, the first train cloth gets a listed trial with no folder and a corrupt mp4, the test
    cloth a corrupt npz; every cloth's last trial is slipped (status -1); trial 1 of each cloth uses float
    metres and a world-frame grip point.
    """
    rng = np.random.default_rng(seed)
    textiles = ["denim", "satin", "velvet", "broadcloth", "woven", "garbardine"]
    root.mkdir(parents=True, exist_ok=True)
    fixture = Icra18Fixture(root, [], {})
    cloth_doc: dict[str, list[int]] = {}
    for i, cloth in enumerate((*train_cloths, *test_cloths)):
        raw, names = _pick_labels(rng, textiles[i % len(textiles)])
        cloth_doc[str(cloth)] = raw
        fixture.raw_labels[cloth] = raw
        fixture.labels[cloth] = names
    split_docs: dict[str, list[dict[str, int]]] = {"train": [], "test": []}
    for split, cloths in (("train", train_cloths), ("test", test_cloths)):
        for cloth in cloths:
            for trial in range(trials_per_cloth):
                status = -1 if trial == trials_per_cloth - 1 else 1
                planned = [FixtureTrial(cloth, trial, status, split)]
                if broken and cloth == train_cloths[0] and trial == 0:
                    planned += [FixtureTrial(cloth, trials_per_cloth, 1, split, "missing_folder"),
                                FixtureTrial(cloth, trials_per_cloth + 1, 1, split, "corrupt_mp4")]
                if broken and cloth == test_cloths[0] and trial == 0:
                    planned.append(FixtureTrial(cloth, trials_per_cloth, 1, split, "corrupt_npz"))
                for t in planned:
                    split_docs[split].append({"cloth_index": t.cloth, "trial_index": t.trial, "status": t.status})
                    if t.broken == "missing_folder":
                        fixture.trials.append(t)
                        continue
                    folder = root / "Data" / str(t.cloth) / str(t.trial)
                    written = _write_trial(folder, t, seed * 1000 + cloth * 10 + t.trial, float_metres=t.trial == 1)
                    fixture.trials.append(written)
    (root / "cloth_metadata.json").write_text(json.dumps(cloth_doc))
    for split, doc in split_docs.items():
        (root / f"{split}_{naming}.json").write_text(json.dumps(doc))
    return fixture


def write_icra18_tar(fixture_root: Path, tar_path: Path, top: str = "Data_ICRA18") -> Path:
    """The fixture as the published archive: one uncompressed tar with everything under `top/`, the JSON
    files first, then Data/ in sorted order (so a truncated copy loses the last trials)."""
    with tarfile.open(tar_path, "w") as tar:
        for path in sorted(fixture_root.glob("*.json")):
            tar.add(path, arcname=f"{top}/{path.name}")
        for path in sorted((fixture_root / "Data").rglob("*")):
            tar.add(path, arcname=f"{top}/{path.relative_to(fixture_root)}", recursive=False)
    return tar_path

"""Small synthetic iteration records for tests that need a recording but not the simulator."""

from __future__ import annotations

import numpy as np

from clothcli.store.catalog import utc_now
from clothcli.store.recording import IterationRecord


def make_record(garment_id: int = 42, session_id: str = "g0042-c-test", iteration_index: int = 0,
                n_frames: int = 12, height: int = 48, width: int = 64, contact: bool = True,
                seed: int = 0) -> IterationRecord:
    """A plausible record: a smooth background and frames with a growing bright disc (the press)."""
    rng = np.random.default_rng(seed + iteration_index)
    yy, xx = np.mgrid[0:height, 0:width]
    background = np.stack([100 + 40 * xx / width, 110 + 30 * yy / height, np.full_like(xx, 120.0)], -1)
    frames = np.empty((n_frames, height, width, 3), np.uint8)
    for t in range(n_frames):
        radius = (t / max(n_frames - 1, 1)) * min(height, width) * 0.35 if contact else 0.0
        disc = ((yy - height / 2) ** 2 + (xx - width / 2) ** 2) < radius**2
        img = background + rng.normal(0, 1.5, background.shape) + 60.0 * disc[..., None]
        frames[t] = np.clip(img, 0, 255).astype(np.uint8)
    now = utc_now()
    return IterationRecord(
        garment_id=garment_id, session_id=session_id, iteration_index=iteration_index, rig_name="test",
        sensor_id="test-0", frames_rgb=frames, frame_time_s=np.arange(n_frames) / 30.0,
        gripper_width_mm=np.linspace(30, 10, n_frames).astype(np.float32),
        gripper_force_n=np.linspace(0, 20, n_frames).astype(np.float32),
        background_rgb=np.clip(background, 0, 255).astype(np.uint8),
        depth_patch_m=rng.uniform(0, 0.02, (64, 64)).astype(np.float32), depth_patch_size_m=0.11,
        grip_point_m=np.array([0.01, -0.02, 0.015]), gripper_yaw_rad=0.3, camera_K=np.eye(3),
        camera_T_cam_to_world=np.eye(4), contact=contact, contact_score=0.2 if contact else 0.0,
        outcome="contact" if contact else "no_contact", started_at=now, finished_at=now,
    )

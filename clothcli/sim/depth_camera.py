"""A Kinect-2-like time-of-flight view of the scene: ray-cast height field, range noise, missing edge pixels.

Each pixel's ray is intersected with the height field by fixed-point iteration on the height under the ray
(the cloth is shallow and the view steep, so four steps converge to well under a millimetre). Noise grows
with range (ToF phase noise, ~1.5 mm at 1 m) and pixels straddling a depth edge come back missing (NaN),
as mixed-pixel rejection does on the real sensor.
"""

from __future__ import annotations

import cv2
import numpy as np

from clothcli.sim.scene import Scene

NOISE_AT_1M_M = 0.0015
EDGE_JUMP_M = 0.006  # neighbour difference that makes a mixed (invalid) pixel
EDGE_DROP_PROBABILITY = 0.7
RANDOM_DROP_PROBABILITY = 0.002


def pixel_rays(K: np.ndarray, T_cam_to_world: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Camera centre (3,) and per-pixel world ray directions (h, w, 3) scaled so camera-z = 1."""
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
    return T_cam_to_world[:3, 3].copy(), cam @ T_cam_to_world[:3, :3].T


class DepthRenderer:
    """Precomputes the rays once per camera; `render` then costs a few remaps."""

    def __init__(self, K: np.ndarray, T_cam_to_world: np.ndarray, width: int, height: int):
        self.K, self.T, self.width, self.height = np.asarray(K, float), np.asarray(T_cam_to_world, float), width, height
        self.centre, self.rays = pixel_rays(self.K, self.T, width, height)
        if np.any(self.rays[..., 2] >= 0):
            raise ValueError("some depth pixels look above the horizon; the camera must look down at the table")

    def ideal_depth(self, scene: Scene) -> np.ndarray:
        """Noise-free range along the optical axis (m) for every pixel."""
        cz = self.centre[2]
        dz = self.rays[..., 2]
        t = (cz - 0.0) / -dz
        hf = scene.height_m
        for _ in range(4):
            px = ((self.centre[0] + t * self.rays[..., 0] - scene.x0_m) / scene.cell_m).astype(np.float32)
            py = ((self.centre[1] + t * self.rays[..., 1] - scene.y0_m) / scene.cell_m).astype(np.float32)
            h = cv2.remap(hf, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
            t = (cz - h.astype(np.float64)) / -dz
        return t.astype(np.float32)

    def render(self, scene: Scene, rng: np.random.Generator) -> np.ndarray:
        depth = self.ideal_depth(scene)
        jump = np.zeros_like(depth)
        jump[:, 1:] = np.abs(np.diff(depth, axis=1))
        jump[1:, :] = np.maximum(jump[1:, :], np.abs(np.diff(depth, axis=0)))
        noisy = depth + rng.standard_normal(depth.shape, dtype=np.float32) * (NOISE_AT_1M_M * depth**2)
        missing = (jump > EDGE_JUMP_M) & (rng.random(depth.shape, dtype=np.float32) < EDGE_DROP_PROBABILITY)
        missing |= rng.random(depth.shape, dtype=np.float32) < RANDOM_DROP_PROBABILITY
        noisy[missing] = np.nan
        return noisy.astype(np.float32)


TABLE_RGB = (118.0, 104.0, 88.0)  # a wooden table top
LIGHT_DIR = np.array([0.25, -0.35, 0.9]) / np.linalg.norm([0.25, -0.35, 0.9])  # room light, mostly overhead
RGB_NOISE = 2.0


def garment_colour(seed: int, garment_id: int) -> tuple[float, float, float]:
    """A dye drawn per garment (independent of every label: colour is not one of the properties)."""
    rng = np.random.default_rng([seed, 0xC01, garment_id])
    hue, sat, val = rng.uniform(0, 180), rng.uniform(40, 200), rng.uniform(70, 230)
    hsv = np.array([[[hue, sat, val]]], np.float32)
    return tuple(float(c) for c in cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0])


def render_rgb(renderer: DepthRenderer, scene: Scene, albedo_rgb: tuple[float, float, float],
               rng: np.random.Generator) -> np.ndarray:
    """A shaded colour view registered to the depth image: albedo × (ambient + Lambert) from the cloth's normals."""
    t = renderer.ideal_depth(scene).astype(np.float64)
    px = ((renderer.centre[0] + t * renderer.rays[..., 0] - scene.x0_m) / scene.cell_m).astype(np.float32)
    py = ((renderer.centre[1] + t * renderer.rays[..., 1] - scene.y0_m) / scene.cell_m).astype(np.float32)
    d_y, d_x = np.gradient(scene.height_m.astype(np.float32), scene.cell_m)
    shade = (LIGHT_DIR[2] - LIGHT_DIR[0] * d_x - LIGHT_DIR[1] * d_y) / np.sqrt(1.0 + d_x**2 + d_y**2)
    shade_px = cv2.remap(shade.astype(np.float32), px, py, cv2.INTER_LINEAR, borderValue=float(LIGHT_DIR[2]))
    cloth = cv2.remap(scene.mask.astype(np.float32), px, py, cv2.INTER_LINEAR, borderValue=0.0)[..., None]
    albedo = cloth * np.asarray(albedo_rgb, np.float32) + (1.0 - cloth) * np.asarray(TABLE_RGB, np.float32)
    light = 0.35 + 0.75 * np.clip(shade_px, 0.0, 1.0)[..., None]
    image = albedo * light + rng.standard_normal(albedo.shape, dtype=np.float32) * RGB_NOISE
    return np.clip(image, 0, 255).astype(np.uint8)

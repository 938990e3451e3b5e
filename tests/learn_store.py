"""A tiny learnable store for the learning tests: real HDF5 files and a real SQLite catalog.

Each garment's GelSight frames carry stripes whose period depends on the garment's labels (so a
network can learn them in a few steps), and a successful iteration's depth patch has a ridge through
the grip point that a failed one lacks (so the depth network has something to learn).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from factories import make_record

from clothcli.perception.contact import VERDICT_VERSION, judge_contact
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog
from clothcli.store.recording import FORMAT_VERSION, iteration_filename, write_iteration


def garment_labels(garment_id: int) -> dict[str, int]:
    schema = load_schema()
    return {p.key: garment_id % p.n_classes for p in schema.properties}


def make_learn_store(root: Path, n_garments: int = 6, iterations: int = 5, n_frames: int = 10,
                     failed_every: int = 4, label: bool = True, height: int = 48, width: int = 64,
                     store_contact: bool = True, format_version: int = FORMAT_VERSION,
                     order: list[int] | None = None, dots: bool = False) -> Path:
    """`store_contact`: each file carries its per-frame contact measure, as collection writes it (False: as
    format-1 files, whose max-contact frame training has to compute). `order`: the garments' insertion order.
    `dots`: a GelSight's printed markers on the background and every frame, moved a pixel where pressed."""
    schema = load_schema()
    with Catalog.open(root) as catalog:
        for g in order if order is not None else range(n_garments):
            catalog.ensure_garment(g, source="sim", name=f"garment {g}", sim_seed=g)
            session_id = f"g{g:04d}-c-test"
            catalog.create_session(session_id, g, "collect", "test", g, "test-0", iterations, {})
            for i in range(iterations):
                success = (i % failed_every) != failed_every - 1
                rec = make_record(garment_id=g, session_id=session_id, iteration_index=i, n_frames=n_frames,
                                  contact=success, seed=100 * g, height=height, width=width)
                _texture(rec, g)
                if dots:
                    _dots(rec)
                _ridge(rec, success, np.random.default_rng(1000 * g + i))
                if store_contact:
                    verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
                    rec.frame_scores, rec.verdict_version = verdict.frame_scores, VERDICT_VERSION
                    rec.max_contact_index = verdict.max_contact_index
                path = write_iteration(catalog.session_dir(g, session_id) / iteration_filename(i), rec,
                                       format_version=format_version)
                catalog.add_iteration(rec, path)
            catalog.set_session_status(session_id, "finished")
            if label:
                catalog.set_labels(g, garment_labels(g), schema, kind="sim_truth", author="test")
    return root


def _texture(rec, garment_id: int) -> None:
    frames = rec.frames_rgb.astype(np.float32)
    pressed = (frames - rec.background_rgb.astype(np.float32)).mean(-1, keepdims=True) > 30
    xx = np.arange(frames.shape[2])[None, None, :, None]
    stripes = 45.0 * np.sin(2 * np.pi * xx / (3.0 + 3.0 * (garment_id % 2)))
    rec.frames_rgb = np.clip(frames + pressed * stripes, 0, 255).astype(np.uint8)


def _dots(rec) -> None:
    """Dark dots of about 2 px every 10 px (a 640-wide sensor's markers at this width), shifted a pixel to
    the right on the frames where they lie in the press."""
    h, w = rec.background_rgb.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w]

    def grid(shift: int) -> np.ndarray:
        rows = ((yy - 5) % 10 == 0) | ((yy - 6) % 10 == 0)
        return rows & (((xx - 5 - shift) % 10 == 0) | ((xx - 6 - shift) % 10 == 0))

    plain = rec.background_rgb.astype(np.float32)
    rec.background_rgb = (plain * np.where(grid(0), 0.5, 1.0)[..., None]).astype(np.uint8)
    for t, frame in enumerate(rec.frames_rgb):
        pressed = (frame.astype(np.float32) - plain).mean(-1) > 20
        dots = np.where(pressed, grid(1), grid(0))
        rec.frames_rgb[t] = (frame * np.where(dots, 0.5, 1.0)[..., None]).astype(np.uint8)


def _ridge(rec, success: bool, rng: np.random.Generator) -> None:
    n = rec.depth_patch_m.shape[0]
    xx = np.arange(n)[None, :]
    ridge = 0.03 * np.exp(-((xx - n / 2) ** 2) / (2 * 4.0**2)) if success else 0.0
    patch = 0.002 * rng.standard_normal((n, n)) + ridge
    patch[rng.random((n, n)) < 0.05] = np.nan
    rec.depth_patch_m = patch.astype(np.float32)

"""Frame selection for the tactile networks (the paper, Sec. IV-A).

Single-image network: the frame of maximum contact. Video network: 9 frames at an equal time step
ending at the max-contact frame. With a fixed step, a thick garment (long deformation) gives a sequence
that starts after contact, a thin one a sequence that starts with blank frames, as the paper describes.
"""

from __future__ import annotations

import numpy as np

SEQUENCE_LENGTH = 9
DEFAULT_STEP_FRAMES = 2


def sequence_indices(max_contact_index: int, n_frames: int, length: int = SEQUENCE_LENGTH,
                     step_frames: int = DEFAULT_STEP_FRAMES, end_shift: int = 0) -> np.ndarray:
    """`length` frame indices at `step_frames` apart ending at the max-contact frame (+ `end_shift`).

    Indices before the first frame repeat frame 0 (the pre-contact blank), so every video gives a
    full-length sequence. `end_shift` and `step_frames` are the training-time jitter the paper uses.
    """
    if n_frames <= 0:
        raise ValueError("an empty video has no frames to select")
    end = int(np.clip(max_contact_index + end_shift, 0, n_frames - 1))
    step = max(int(step_frames), 1)
    idx = end - step * np.arange(length - 1, -1, -1)
    return np.clip(idx, 0, n_frames - 1).astype(np.int64)


def jittered_sequence_indices(max_contact_index: int, n_frames: int, rng: np.random.Generator,
                              length: int = SEQUENCE_LENGTH, step_frames: int = DEFAULT_STEP_FRAMES,
                              max_shift: int = 1) -> np.ndarray:
    """Training augmentation: the end moves by up to ±max_shift frames, the step by ±1."""
    shift = int(rng.integers(-max_shift, 1))  # never past the max-contact frame: force only rises
    step = max(1, step_frames + int(rng.integers(-1, 2)))
    return sequence_indices(max_contact_index, n_frames, length, step, shift)

"""Fidelity figures of the renderer against the real taxim presses, and the picture docs/figures/sim_fidelity.png.

Run: .venv/bin/python bench/figure_sim.py   (prints, for the GelSight's 48 and the Mini's 24 real presses, the
blob-radius, per-channel change and ring figures against the goals of issue 12; the picture shows four presses
of each pack: real frame, rendered frame, and each one's |frame - f0| (x3), side by side)
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from clothcli.sim.fidelity import fidelity_figures, render_press
from clothcli.sim.taxim_packs import load_ball_presses

SHOWN = {"gelsight": (0, 14, 30, 44), "gelsight_mini": (0, 6, 13, 19)}
TILE = (224, 168)


def _label(image: np.ndarray, text: str) -> np.ndarray:
    out = image.copy()
    cv2.putText(out, text, (5, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _row(sensor: str, i: int) -> np.ndarray:
    presses = load_ball_presses(sensor)
    real, f0, ours = presses.frames_rgb[i], presses.background_rgb, render_press(sensor, i)

    def diff(frame: np.ndarray) -> np.ndarray:
        return np.clip(np.abs(frame.astype(np.int16) - f0) * 3, 0, 255).astype(np.uint8)

    tiles = [(real, f"{sensor} {i}: real"), (ours, "rendered"), (diff(real), "|real - f0| x3"),
             (diff(ours), "|rendered - f0| x3")]
    return np.concatenate([_label(cv2.resize(t, TILE, interpolation=cv2.INTER_AREA), s) for t, s in tiles], axis=1)


def main() -> None:
    rows = []
    for sensor, shown in SHOWN.items():
        print("\n".join(fidelity_figures(sensor).lines()))
        rows += [_row(sensor, i) for i in shown]
    out = Path(__file__).resolve().parents[1] / "docs" / "figures" / "sim_fidelity.png"
    cv2.imwrite(str(out), cv2.cvtColor(np.concatenate(rows, axis=0), cv2.COLOR_RGB2BGR))
    print(out)


if __name__ == "__main__":
    main()

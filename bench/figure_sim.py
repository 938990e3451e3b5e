"""Writes docs/figures/sim_fidelity.png: real ball presses (top) vs our renders (bottom), real calibration."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from clothcli.sim.fidelity import compare_press, load_ball_presses
from clothcli.sim.gelsight import OpticalModel, load_calibration


def main() -> None:
    presses = load_ball_presses()
    optics = OpticalModel(load_calibration(), 320, 240)
    top, bottom = [], []
    for i in (0, 12, 24, 36):
        comp, ours = compare_press(optics, presses, i)
        top.append(cv2.resize(presses.frames_rgb[i], (320, 240), interpolation=cv2.INTER_AREA))
        cv2.putText(ours, f"MAE {comp.intensity_mae:.1f}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1)
        bottom.append(ours)
    sheet = np.concatenate([np.concatenate(top, 1), np.concatenate(bottom, 1)], 0)
    out = Path(__file__).resolve().parents[1] / "docs" / "figures" / "sim_fidelity.png"
    cv2.imwrite(str(out), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    print(out)


if __name__ == "__main__":
    main()

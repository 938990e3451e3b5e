"""Does a property's physical cause reach the rendered frame? A controlled reading of the simulator.

For garments of the benchmark's generator, one cause at a time is scaled (×0, ×0.25, ×1, ×4: absent, a
class or two smoother, as drawn, rougher) with everything else held, the press is rendered through the real
press geometry and sensor model, and a fine-detail measure of the change image is taken: the RMS of a
band-pass (difference of Gaussians) of each colour channel's change where the cloth touches the gel, in
three bands from a weave's finest period to a knit's (BANDS_MM: periods of about 0.25, 0.5 and 1 mm). The
frame at ×0 holds what the markers, the sensor noise and the press's own shape give each band; a cause that
reaches the sensor moves the measure well above it. Causes: the weave relief's depth (smoothness), read at
the force limit; the loose fibres (fuzziness), read at a light touch (2 N), since a firm press flattens them.

Run: .venv/bin/python bench/pathway_audit.py [--garments 12] [--width 320] [--no-markers | --remove-markers]
(`--no-markers`: the same sensor with its printed dots left off, to see what they add to the floor;
`--remove-markers`: the dots printed, then removed from the frame and the background as the tactile networks'
input does by default, `perception/markers.py`.)
"""

from __future__ import annotations

import argparse
import dataclasses

import cv2
import numpy as np

from clothcli.perception.markers import remove_markers
from clothcli.sim.garments import generate_garment
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.learnability import FORCE_LIMIT_N, held_fold
from clothcli.sim.press import build_press
from clothcli.sim.sensors import SimSensor, sensor_spec

SCALES = (0.0, 0.25, 1.0, 4.0)
BANDS_MM = ((0.04, 0.08), (0.08, 0.16), (0.16, 0.32))  # each band's two Gaussian widths
LIGHT_TOUCH_N = 2.0
FUZZY_MM = 0.006  # the least fuzz of an "a little fuzzy" garment (garments.FUZZ_MM)


def fine_detail(diff: np.ndarray, pressed: np.ndarray, mm_per_px: float) -> list[float]:
    """RMS of the band-passed change where `pressed` (the cloth touches the gel), per band of BANDS_MM, over the
    three colour channels taken apart: each LED lights the slopes from its own side, so a grey mean of the three
    would cancel most of a texture's shading."""
    if pressed.sum() < 100:
        return [float("nan")] * len(BANDS_MM)
    out = []
    for lo_mm, hi_mm in BANDS_MM:
        band = cv2.GaussianBlur(diff, (0, 0), lo_mm / mm_per_px) - cv2.GaussianBlur(diff, (0, 0), hi_mm / mm_per_px)
        out.append(float(np.sqrt((band[pressed] ** 2).mean())))
    return out


def reading(sensor: SimSensor, garment, field: str, scale: float, force_n: float, remove: bool = False
            ) -> list[float]:
    texture = dataclasses.replace(garment.texture, **{field: max(getattr(garment.texture, field) * scale, 1e-9)})
    varied = dataclasses.replace(garment, texture=texture)
    optics = sensor.optics
    press = build_press(varied, held_fold(varied, np.random.default_rng(1)), optics.dome_mm, optics.mm_per_px,
                        np.random.default_rng(5))
    indentation = press.indentation(force_n)
    frame = sensor.render(indentation, press.shear_dir, press.shear_gain_mm, np.random.default_rng(6))
    background = sensor.blank_rgb
    if remove:
        frame, background = remove_markers(frame), remove_markers(np.clip(np.rint(background), 0, 255).astype(np.uint8))
    return fine_detail(frame.astype(np.float32) - background, indentation > 0.0, optics.mm_per_px)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--garments", type=int, default=12)
    parser.add_argument("--width", type=int, default=320, help="GelSight render width (4:3)")
    what = parser.add_mutually_exclusive_group()
    what.add_argument("--no-markers", action="store_true", help="leave the sensor's printed dots off")
    what.add_argument("--remove-markers", action="store_true", help="print the dots, then remove them")
    args = parser.parse_args()
    spec = sensor_spec(0)
    if args.no_markers:
        spec = dataclasses.replace(spec, marker_darkness=0.0)
    sensor = SimSensor(spec, OpticalModel(load_calibration(), args.width, args.width * 3 // 4))
    pool = [generate_garment(0, gid) for gid in range(1, 400)]
    garments = pool[:args.garments]
    fuzzy = [g for g in pool if g.texture.fuzz_mm >= FUZZY_MM][:args.garments]  # most garments are not fuzzy
    print(f"{len(garments)} garments at {args.width}x{args.width * 3 // 4}: fine detail inside the press (RMS "
          "levels), median over garments, (its median ratio to the cause absent), and its spread between the garments "
          "as drawn (coefficient of variation)")
    for label, field, force, chosen in (
            ("relief depth (smoothness), force limit", "amplitude_mm", FORCE_LIMIT_N, garments),
            ("loose fibres (fuzziness), light touch, garments at least a little fuzzy", "fuzz_mm", LIGHT_TOUCH_N,
             fuzzy)):
        table = np.array([[reading(sensor, g, field, s, force, args.remove_markers) for s in SCALES]
                          for g in chosen])  # (g, s, band)
        print(f"  {label} ({len(chosen)}):")
        for b, (lo_mm, hi_mm) in enumerate(BANDS_MM):
            cells = table[:, :, b]
            median = np.nanmedian(cells, axis=0)
            ratio = np.nanmedian(cells / cells[:, :1], axis=0)
            shown = ", ".join(f"×{s:g} {m:.2f} ({r:.2f})" for s, m, r in zip(SCALES, median, ratio, strict=True))
            spread = np.nanstd(cells[:, 2]) / np.nanmean(cells[:, 2])
            print(f"    band {lo_mm}-{hi_mm} mm: {shown}; between garments cv {spread:.2f}")


if __name__ == "__main__":
    main()

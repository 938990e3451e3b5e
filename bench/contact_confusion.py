"""The contact verdict's confusion on REAL GelSight frames: real presses against drifted real backgrounds.

Run: .venv/bin/python bench/contact_confusion.py   (both taxim packs at 640x480, 320x240 and 160x120; the cases
are those of tests/test_perception_contact.py: every press as it is and under a combined drift, f0 under each
drift class of issue 12 and eight combinations, and each press frame's far field under a combined drift;
prints the confusion, the lowest press score and the highest background score against the area threshold)
"""

from __future__ import annotations

from clothcli.perception.contact import judge_contact
from clothcli.sim.taxim_packs import SENSORS, load_ball_presses, verdict_cases

SIZES = ((640, 480), (320, 240), (160, 120))


def main() -> None:
    print(f"{'pack':<14} {'size':<8} {'presses: contact':>17} {'missed':>7} {'backgrounds: clear':>19} "
          f"{'false contact':>14} {'lowest press':>13} {'highest background':>19}")
    for sensor in SENSORS:
        presses = load_ball_presses(sensor)
        for size in SIZES:
            background, cases = verdict_cases(presses, size)
            tp = fn = tn = fp = 0
            low_press, high_background = 1.0, 0.0
            for case in cases:
                verdict = judge_contact(case.frame_rgb[None], background)
                if case.contact:
                    tp, fn = tp + verdict.contact, fn + (not verdict.contact)
                    low_press = min(low_press, verdict.score)
                else:
                    tn, fp = tn + (not verdict.contact), fp + verdict.contact
                    high_background = max(high_background, verdict.score)
            print(f"{sensor:<14} {size[0]}x{size[1]:<4} {tp:>17} {fn:>7} {tn:>19} {fp:>14} {low_press:>13.2%} "
                  f"{high_background:>19.2%}")


if __name__ == "__main__":
    main()

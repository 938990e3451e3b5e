"""Textile type from rendered frames: seen vs unseen garments (a larger run of tests/test_sim_learnability.py).

Run: .venv/bin/python bench/study_sim_textiles.py [WIDTH]   (default 640: the real sensor's resolution)
"""

from __future__ import annotations

import sys
import time

from clothcli.sim.learnability import textile_study

TEXTILES = ("cotton", "polyester", "broadcloth", "denim", "wool", "suit", "knit", "fleece")


def main() -> None:
    width = int(sys.argv[1]) if len(sys.argv) > 1 else 640
    t0 = time.process_time()
    r = textile_study(TEXTILES, seen_per_textile=4, unseen_per_textile=3, presses_per_garment=14, train_presses=10,
                      width=width, height=width * 3 // 4, seed=0)
    print(f"{len(r.textiles)} textiles at {width}x{width * 3 // 4}: seen garments {r.seen_accuracy:.2f} "
          f"(n={r.n_seen_test}), unseen garments {r.unseen_accuracy:.2f} (n={r.n_unseen_test}), chance {r.chance:.3f}; "
          f"trained on {r.n_train} presses; {time.process_time() - t0:.0f} s CPU")


if __name__ == "__main__":
    main()

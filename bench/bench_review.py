"""Review benchmarks: what a reviewer waits for between two keypresses, and what an export costs.

    .venv/bin/python bench/bench_review.py [--repeats N]

On a synthetic iteration the size the simulated rig records (30 frames of 640×480×3):
1. verdict: `Catalog.add_review`, one committed SQLite write (WAL) — the wait after `v` / `i`;
2. next item: read the recording + judge contact + render the preview PNG (the interactive review does this for
   the next iteration in a worker thread while the reviewer looks at the current one);
3. contact sheet: the same read + render of the full sheet (`review --export`, `show`).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from bench_collect import _median_ms  # noqa: E402  (the same timing helper)
from factories import make_record  # noqa: E402

from clothcli.review.export import render_sheet  # noqa: E402
from clothcli.review.inspect import inspect_row  # noqa: E402
from clothcli.store.catalog import Catalog  # noqa: E402
from clothcli.store.recording import iteration_filename, write_iteration  # noqa: E402
from clothcli.viz.preview import render_preview  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        catalog = Catalog.open(root)
        catalog.ensure_garment(42, "sim")
        catalog.create_session("g0042-c-bench", 42, "collect", "bench", 0, "b", 1, {})
        rec = make_record(session_id="g0042-c-bench", n_frames=30, height=480, width=640)
        path = write_iteration(catalog.session_dir(42, "g0042-c-bench") / iteration_filename(0), rec)
        row = catalog.iteration(catalog.add_iteration(rec, path))

        verdict_ms = _median_ms(lambda: catalog.add_review(row.id, "valid"), args.repeats * 10)

        def next_item() -> None:
            insp = inspect_row(catalog, row)
            render_preview(insp.rec, insp.analysis, root / "preview.png")

        def sheet() -> None:
            render_sheet(inspect_row(catalog, row), root / "sheet.png")

        next_ms = _median_ms(next_item, args.repeats)
        sheet_ms = _median_ms(sheet, args.repeats)
        catalog.close()
    print(f"verdict commit (add_review):           {verdict_ms:8.2f} ms median")
    print(f"next item (read + contact + preview):  {next_ms:8.1f} ms median")
    print(f"contact sheet (read + contact + PNG):  {sheet_ms:8.1f} ms median  "
          f"({1000 / sheet_ms:.2f} sheets/s for --export)")


if __name__ == "__main__":
    main()

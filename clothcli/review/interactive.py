"""The interactive review: one iteration at a time, one key per decision, each verdict committed at once.

The queue is fixed when the review starts (so `b` can go back to an iteration just decided); each
iteration's state is re-read from the catalog when it is shown, so another reviewer's verdict shows up.
A note (`n`) is kept for the iteration on screen and saved with the verdict given next.

While the reviewer looks at one iteration, a worker thread reads the next recording and renders its
preview (file work only; the catalog connection stays on the main thread), so the next one shows at once.
"""

from __future__ import annotations

import math
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from rich.console import Console
from rich.table import Table
from rich.text import Text

from clothcli.errors import RecordingError
from clothcli.perception.contact import ContactVerdict, judge_contact
from clothcli.review.inspect import Inspection, auto_text, effective_text, review_text
from clothcli.review.keys import KeyReader
from clothcli.review.verdicts import SOURCE_PERSON
from clothcli.store.catalog import Catalog, IterationRow
from clothcli.store.recording import IterationRecord, read_iteration
from clothcli.viz.preview import render_preview
from clothcli.viz.terminal import show_image

KEYS_HELP = "[bold]v[/] valid  [bold]i[/] invalid  [bold]s[/] skip  [bold]b[/] back  [bold]n[/] note  [bold]q[/] quit"
KEY_VERDICTS = {"v": "valid", "i": "invalid"}


@dataclass
class ReviewSummary:
    valid: int = 0
    invalid: int = 0
    skipped: int = 0
    finished: bool = False  # the end of the queue was reached (rather than q / end of input)


class ReviewLoop:
    def __init__(self, catalog: Catalog, rows: list[IterationRow], console: Console, keys: KeyReader,
                 preview_dir: Path, show_images: bool, author: str = ""):
        self.catalog = catalog
        self.rows = rows
        self.console = console
        self.keys = keys
        self.preview_dir = Path(preview_dir)
        self.show_images = show_images
        self.author = author
        self.notes: dict[int, str] = {}
        self.summary = ReviewSummary()

    def run(self) -> ReviewSummary:
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="review-preview")
        self._prepared: dict[int, Future] = {}
        try:
            pos = 0
            while 0 <= pos < len(self.rows):
                step = self._review_one(pos)
                if step is None:
                    return self.summary
                pos += step
            self.summary.finished = True
            return self.summary
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def _prepare(self, row: IterationRow) -> None:
        """Start reading `row`'s recording and rendering its preview in the worker, if not started yet."""
        if row.id not in self._prepared:
            self._prepared[row.id] = self._pool.submit(
                _prepare_files, self.catalog.iteration_path(row), self.preview_dir / f"preview_{row.id}.png")

    def _take(self, row: IterationRow) -> Future:
        """The prepared (record, contact analysis, preview PNG); handed over, so memory holds ~two records."""
        self._prepare(row)
        return self._prepared.pop(row.id)

    def _review_one(self, pos: int) -> int | None:
        """Show rows[pos] and handle keys until one moves on: +1, -1, or None to quit."""
        row = self.catalog.iteration(self.rows[pos].id)
        self._show(pos, row)
        while True:
            self.console.print(f"{KEYS_HELP} > ", end="")
            key = self.keys.read_key()
            self.console.print("" if key is None else key, highlight=False)
            if key is None or key == "q":
                return None
            if key in KEY_VERDICTS:
                self._decide(row, KEY_VERDICTS[key])
                return +1
            if key == "s":
                self.summary.skipped += 1
                self.console.print(f"skipped {row.ref}", highlight=False)
                return +1
            if key == "b":
                if pos == 0:
                    self.console.print("[yellow]this is the first iteration of the queue[/]")
                    continue
                return -1
            if key == "n":
                self._take_note(row)
                continue
            if key == "":
                continue
            self.console.print(f"[yellow]unknown key {key!r}[/]", highlight=False)

    def _decide(self, row: IterationRow, verdict: str) -> None:
        note = self.notes.pop(row.id, "")
        self.catalog.add_review(row.id, verdict, source=SOURCE_PERSON, author=self.author, note=note)
        setattr(self.summary, verdict, getattr(self.summary, verdict) + 1)
        colour = "green" if verdict == "valid" else "red"
        # the line a watcher (or a test) can rely on: printed only after the catalog write committed
        self.console.print(f"recorded {verdict} for {row.ref} (id {row.id})", style=colour, highlight=False)

    def _take_note(self, row: IterationRow) -> None:
        self.console.print("note (Enter to keep, empty to clear): ", end="")
        text = self.keys.read_line()
        if text is None:
            return
        if text.strip():
            self.notes[row.id] = text.strip()
            self.console.print("note kept; it is saved with the next verdict on this iteration")
        else:
            self.notes.pop(row.id, None)
            self.console.print("note cleared")

    def _show(self, pos: int, row: IterationRow) -> None:
        self.console.rule(Text(f"{pos + 1}/{len(self.rows)}  {row.ref}  (id {row.id})", style="bold"))
        future = self._take(row)
        if pos + 1 < len(self.rows):
            self._prepare(self.rows[pos + 1])
        try:
            rec, analysis, preview = future.result()
        except RecordingError as exc:
            self.console.print(f"[red]cannot read the recording:[/] {exc}", highlight=False)
            self.console.print(_row_table(row))
            return
        insp = Inspection(rec, self.catalog.iteration_path(row), row, analysis, self.catalog.review_history(row.id))
        self.console.print(_inspection_table(insp, self.notes.get(row.id, "")))
        show_image(self.console, preview, self.show_images)


def _prepare_files(path: Path, preview_path: Path) -> tuple[IterationRecord, ContactVerdict, Path]:
    rec = read_iteration(path)
    analysis = judge_contact(rec.frames_rgb, rec.background_rgb)
    return rec, analysis, render_preview(rec, analysis, preview_path)


def _row_table(row: IterationRow) -> Table:
    table = Table(show_header=False, box=None, pad_edge=False)
    table.add_row("garment", str(row.garment_id))
    table.add_row("automatic", f"{'contact' if row.contact else 'no contact'} (score {row.contact_score:.3f})")
    table.add_row("review", row.review_state)
    return table


def _inspection_table(insp: Inspection, pending_note: str) -> Table:
    rec, a = insp.rec, insp.analysis
    table = Table(show_header=False, box=None, pad_edge=False)
    table.add_column(style="bold")
    table.add_column()
    table.add_row("garment / session", f"{rec.garment_id} / {rec.session_id} #{rec.iteration_index}")
    table.add_row("outcome", rec.outcome + (f" ({rec.fault_reason})" if rec.fault_reason else ""))
    table.add_row("automatic verdict", auto_text(rec))
    table.add_row("contact measure", f"touched share max {100 * a.score:.1f} % at frame #{a.max_contact_index} "
                                     f"({insp.max_contact_time_s:.3f} s) of {rec.n_frames}")
    force = f"{float(rec.gripper_force_n.max()):.1f} N" if rec.n_frames else "-"
    table.add_row("grip", f"yaw {math.degrees(rec.gripper_yaw_rad):.1f}°, force max {force}")
    table.add_row("review", f"{review_text(insp)}; effective {effective_text(insp)}")
    for review in insp.history[-3:]:
        note = f" — {review['note']}" if review["note"] else ""
        table.add_row("", f"#{review['id']} {review['verdict']} by {review['author']} ({review['source']}) "
                          f"{review['created_at']}{note}")
    if pending_note:
        table.add_row("note (pending)", pending_note)
    return table

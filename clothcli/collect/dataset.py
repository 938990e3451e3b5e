"""A whole simulated collection: many garments, one collect session each, in separate processes.

Each worker process runs one garment's session at a time and writes that session's files itself; the
only shared thing is the catalog, whose writes SQLite serializes (WAL + busy timeout). A session is
tagged with the dataset seed in its config, so re-running the same command finds every garment's
session: finished ones are skipped, interrupted ones resumed, missing ones started. The garment
generator's seed is the dataset seed; each garment's session seed derives from (dataset seed, id).
"""

from __future__ import annotations

import multiprocessing
import queue as queue_module
import signal
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.collect.session import StopRequest, collect, new_plan, resume_plan
from clothcli.errors import ClothError
from clothcli.store.catalog import Catalog


@dataclass(frozen=True)
class Preset:
    garments: int
    iterations: int  # per garment
    total_iterations: int | None = None  # spread over the garments when set (the paper's 6616)
    tactile_size: tuple[int, int] | None = None  # (width, height) override of the GelSight resolution


PRESETS = {
    "full": Preset(garments=153, iterations=43, total_iterations=6616),
    "small": Preset(garments=8, iterations=6, tactile_size=(320, 240)),
}


def iterations_per_garment(garments: int, iterations: int, total: int | None = None) -> list[int]:
    """Iterations for each garment: `iterations` each, or `total` spread as evenly as whole numbers allow."""
    if garments <= 0 or iterations <= 0:
        raise ClothError("a dataset needs at least one garment and one iteration per garment")
    if total is None:
        return [iterations] * garments
    base, extra = divmod(int(total), garments)
    return [base + (1 if i < extra else 0) for i in range(garments)]


def session_seed(dataset_seed: int, garment_id: int) -> int:
    return int(np.random.SeedSequence([int(dataset_seed), int(garment_id), 0xDA7A]).generate_state(1)[0] >> 1)


@dataclass(frozen=True)
class GarmentJob:
    root: str
    garment_id: int
    iterations: int
    dataset_seed: int
    rig_path: str | None = None
    device_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)


@dataclass(frozen=True)
class GarmentOutcome:
    garment_id: int
    session_id: str
    status: str  # 'finished', 'interrupted', 'aborted', 'skipped' (already complete), 'not started'

    done: int
    contact: int
    faults: int
    frames: int
    message: str = ""


def dataset_session(catalog: Catalog, garment_id: int, dataset_seed: int) -> dict[str, Any] | None:
    """This dataset's session on the garment, if one was started."""
    for row in catalog.sessions(garment_id):
        if row["kind"] == "collect" and row["config"].get("dataset_seed") == int(dataset_seed):
            return row
    return None


def _outcome_from_rows(catalog: Catalog, garment_id: int, session_id: str, status: str) -> GarmentOutcome:
    rows = catalog.iterations(session_id=session_id)
    return GarmentOutcome(garment_id, session_id, status, len(rows), sum(r.contact for r in rows),
                          sum(r.outcome == "fault" for r in rows), sum(r.n_frames for r in rows))


def collect_garment(job: GarmentJob, events: Any = None, stop_event: Any = None) -> GarmentOutcome:
    """Start, resume or skip one garment's session. `events` (a queue) gets (garment id, contact or None,
    iterations, contacts): once at the start for what a resumed session had done, then per iteration."""
    if stop_event is not None and stop_event.is_set():
        return GarmentOutcome(job.garment_id, "", "not started", 0, 0, 0, 0)
    catalog = Catalog.open(job.root)
    try:
        existing = dataset_session(catalog, job.garment_id, job.dataset_seed)
        if existing is not None:
            done = catalog.next_iteration_index(existing["session_id"])
            if existing["status"] == "finished" and done >= job.iterations:
                return _outcome_from_rows(catalog, job.garment_id, existing["session_id"], "skipped")
            plan = resume_plan(catalog, existing["session_id"], job.garment_id, job.iterations)
        else:
            seed = session_seed(job.dataset_seed, job.garment_id)
            plan = new_plan(job.garment_id, job.iterations, job.rig_path, seed, device_overrides=job.device_overrides,
                            extra={"dataset_seed": int(job.dataset_seed)})

        def on_event(kind: str, payload: dict[str, Any]) -> None:
            if events is None:
                return
            if kind == "start":  # a resumed session: what it had done counts as progress too
                events.put((job.garment_id, None, int(payload["counts"].done), int(payload["counts"].contact)))
            elif kind == "iteration":
                contact = bool(payload["record"].contact)
                events.put((job.garment_id, contact, 1, int(contact)))

        result = collect(catalog, plan, resume=existing is not None, stop=StopRequest(stop_event),
                         on_event=on_event, garment_seed=job.dataset_seed)
        c = result.counts
        return GarmentOutcome(job.garment_id, plan.session_id, result.status, c.done, c.contact, c.faults, c.frames,
                              result.message)
    finally:
        catalog.close()


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; workers finish their iteration


def run_dataset(jobs: list[GarmentJob], n_workers: int, on_iteration: Callable[[int, int, int], None] | None = None,
                on_garment: Callable[[GarmentOutcome], None] | None = None) -> list[GarmentOutcome]:
    """Run the garments' sessions on `n_workers` processes; `on_iteration(garment, iterations, contacts)`
    reports progress. Ctrl-C: every worker finishes its iteration in
    flight, the sessions are marked interrupted, and KeyboardInterrupt is raised here afterwards."""
    ctx = multiprocessing.get_context("spawn")
    outcomes: list[GarmentOutcome] = []
    with ctx.Manager() as manager:
        events, stop_event = manager.Queue(), manager.Event()
        interrupted = False
        with ProcessPoolExecutor(max_workers=max(1, n_workers), mp_context=ctx, initializer=_ignore_sigint) as pool:
            pending = {pool.submit(collect_garment, job, events, stop_event) for job in jobs}

            def drain() -> None:
                while True:
                    try:
                        gid, _, iterations, contacts = events.get_nowait()
                    except queue_module.Empty:
                        return
                    if on_iteration and iterations:
                        on_iteration(gid, iterations, contacts)

            while pending:
                try:
                    finished, pending = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
                    drain()
                    for fut in finished:
                        if fut.cancelled():
                            continue
                        outcome = fut.result()
                        outcomes.append(outcome)
                        if on_garment:
                            on_garment(outcome)
                except KeyboardInterrupt:
                    interrupted = True
                    stop_event.set()  # running sessions stop after their iteration in flight
                    for fut in pending:
                        fut.cancel()  # garments not started stay untouched: a re-run starts them
            drain()
        if interrupted:
            raise KeyboardInterrupt
    return sorted(outcomes, key=lambda o: o.garment_id)


def dataset_jobs(root: Path, garments: int, iterations: int, total: int | None, seed: int, rig_path: str | None,
                 tactile_size: tuple[int, int] | None, first_garment_id: int = 1) -> list[GarmentJob]:
    overrides = {"tactile": {"width": tactile_size[0], "height": tactile_size[1]}} if tactile_size else {}
    counts = iterations_per_garment(garments, iterations, total)
    return [GarmentJob(str(root), first_garment_id + i, n, seed, rig_path, overrides) for i, n in enumerate(counts)]

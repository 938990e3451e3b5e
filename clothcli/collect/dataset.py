"""A whole simulated collection: many garments, one collect session each, in separate processes.

Each worker process runs one garment's session at a time and writes that session's files itself; the
only shared thing is the catalog, whose writes SQLite serializes (WAL + busy timeout). A session is
tagged with the dataset seed in its config, so re-running the same command finds every garment's
session: finished ones are skipped, interrupted ones resumed, missing ones started. The garment
generator's seed is the dataset seed; each garment's session seed derives from (dataset seed, id).
"""

from __future__ import annotations

import multiprocessing
import os
import queue as queue_module
import shutil
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.children import kill_processes, start_worker
from clothcli.collect.session import StopRequest, collect, new_plan, resume_plan
from clothcli.errors import ClothError
from clothcli.store.catalog import CATALOG_FILENAME, Catalog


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

# Size and time of one simulated iteration, measured on the default rig: format 2 stores frames raw (3 bytes
# per pixel, a checksum per chunk); ~0.63 MB per iteration is the rest (the deflated depth image, patch,
# background). Frames per iteration: 26.6 on average, 9 to 60, over 36 iterations of `sim dataset --garments 6
# --iterations 6 --seed 3` (slipped grips record the longest closures); the paper's rig records 10-25; the
# benchmark of `## Learning` (the full preset at 320x240) averaged 12.1. Disk estimates err high: they guard the
# disk. Time, on one core of this project's 2-core machine, quiet: each garment's session (scene, cameras) then
# each iteration, fitted to `--garments 24 --iterations 3 -j 1` at 160x120, 320x240 and 640x480 (31.8, 32.4,
# 41.3 s) and 153 x 12 at 320x240 on 2 workers (238 s; the full preset there: 635 s, estimated 12 min); the
# constants before (0.12 s + 0.2 us/px, no garment term) were 2x low.
FRAMES_PER_ITERATION = 30
FRAME_BYTES_PER_PIXEL = 3.0
ITERATION_OVERHEAD_BYTES = 0.63e6
GARMENT_SECONDS = 0.72
ITERATION_SECONDS = 0.16
ITERATION_SECONDS_PER_PIXEL = 0.46e-6
WORKER_START_SECONDS = 3.0  # a spawned worker imports numpy, h5py and the simulator before its first iteration
FREE_SPACE_MARGIN = 1.1  # refuse unless the free space exceeds the estimate by 10 %


@dataclass(frozen=True)
class DatasetEstimate:
    iterations: int  # still to collect (a re-run counts only what is missing)
    bytes: float
    seconds: float
    free_bytes: int
    where: Path  # the existing folder the free space was measured on

    @property
    def fits(self) -> bool:
        return self.free_bytes >= self.bytes * FREE_SPACE_MARGIN


def iteration_bytes(tactile_size: tuple[int, int]) -> float:
    return ITERATION_OVERHEAD_BYTES + FRAMES_PER_ITERATION * tactile_size[0] * tactile_size[1] * FRAME_BYTES_PER_PIXEL


def iteration_seconds(tactile_size: tuple[int, int]) -> float:
    return ITERATION_SECONDS + ITERATION_SECONDS_PER_PIXEL * tactile_size[0] * tactile_size[1]


def estimate_dataset(root: Path, jobs: list[GarmentJob], tactile_size: tuple[int, int], n_workers: int
                     ) -> DatasetEstimate:
    """Disk and time the jobs will still take at this GelSight resolution, and the free space where they go."""
    left = remaining_per_job(root, jobs)
    todo = sum(left)
    parallel = max(1, min(n_workers, os.cpu_count() or 1, len(jobs)))
    where = existing_folder(root)
    work = sum(n > 0 for n in left) * GARMENT_SECONDS + todo * iteration_seconds(tactile_size)
    seconds = WORKER_START_SECONDS + work / parallel if todo else 0.0
    return DatasetEstimate(todo, todo * iteration_bytes(tactile_size), seconds, free_bytes(where), where)


def existing_folder(path: Path) -> Path:
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def free_bytes(folder: Path) -> int:
    """Free space for this user on the file system holding `folder`."""
    return int(shutil.disk_usage(folder).free)


def remaining_per_job(root: Path, jobs: list[GarmentJob]) -> list[int]:
    """Per job, the iterations it still has to collect: a re-run of the same command skips what is stored."""
    if not (Path(root) / CATALOG_FILENAME).exists():
        return [j.iterations for j in jobs]
    with Catalog.open(root, create=False, readonly=None) as catalog:
        left = []
        for job in jobs:
            existing = dataset_session(catalog, job.garment_id, job.dataset_seed)
            done = catalog.next_iteration_index(existing["session_id"]) if existing else 0
            left.append(max(0, job.iterations - done))
    return left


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


_worker_events: Any = None  # set in each worker process by `_start_dataset_worker`
_worker_stop: Any = None


def _start_dataset_worker(parent_pid: int, events: Any, stop_event: Any) -> None:
    global _worker_events, _worker_stop
    start_worker(parent_pid)  # signals are the parent's to decide; die with the parent
    _worker_events, _worker_stop = events, stop_event


def _collect_in_worker(job: GarmentJob) -> GarmentOutcome:
    return collect_garment(job, _worker_events, _worker_stop)


def run_dataset(jobs: list[GarmentJob], n_workers: int, on_iteration: Callable[[int, int, int], None] | None = None,
                on_garment: Callable[[GarmentOutcome], None] | None = None) -> list[GarmentOutcome]:
    """Run the garments' sessions on `n_workers` processes; `on_iteration(garment, iterations, contacts)`
    reports progress. Ctrl-C (or SIGTERM/SIGHUP, which the CLI hands to the same handler): every worker
    finishes its iteration in flight, the sessions are marked interrupted, and KeyboardInterrupt is raised
    here afterwards; a second one abandons the iterations in flight (workers killed, no partial file under
    a final name). No worker outlives this call."""
    ctx = multiprocessing.get_context("spawn")
    outcomes: list[GarmentOutcome] = []
    events, stop_event = ctx.Queue(), ctx.Event()  # inherited by the workers: no manager process to leak
    interrupted = abandoned = False
    pool = ProcessPoolExecutor(max_workers=max(1, n_workers), mp_context=ctx, initializer=_start_dataset_worker,
                               initargs=(os.getpid(), events, stop_event))
    try:
        pending = {pool.submit(_collect_in_worker, job) for job in jobs}

        def drain() -> None:
            while True:
                try:
                    gid, _, iterations, contacts = events.get_nowait()
                except (queue_module.Empty, OSError, ValueError):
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
                if interrupted:  # the second signal: give up the iterations in flight
                    abandoned = True
                    break
                interrupted = True
                stop_event.set()  # running sessions stop after their iteration in flight
                for fut in pending:
                    fut.cancel()  # garments not started stay untouched: a re-run starts them
        drain()
    finally:
        workers = list((getattr(pool, "_processes", None) or {}).values())
        if workers and (abandoned or not (interrupted or len(outcomes) == len(jobs))):
            kill_processes(workers)  # abandoned, or an error here: nothing waits for their iterations
        pool.shutdown(wait=True, cancel_futures=True)
        events.close()
        events.join_thread()
    if interrupted:
        raise KeyboardInterrupt
    return sorted(outcomes, key=lambda o: o.garment_id)


def dataset_jobs(root: Path, garments: int, iterations: int, total: int | None, seed: int, rig_path: str | None,
                 tactile_size: tuple[int, int] | None, first_garment_id: int = 1) -> list[GarmentJob]:
    overrides = {"tactile": {"width": tactile_size[0], "height": tactile_size[1]}} if tactile_size else {}
    counts = iterations_per_garment(garments, iterations, total)
    return [GarmentJob(str(root), first_garment_id + i, n, seed, rig_path, overrides) for i, n in enumerate(counts)]

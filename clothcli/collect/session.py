"""A collection session on one garment: set-up, the iteration loop, resume, and the stop rules.

Each iteration enters the store through the catalog's one commit (file fsynced and renamed into place,
then the row committed), so a crash at any moment leaves finished files only; a file that was finished
but not yet indexed when the process died is indexed when the session is resumed (`reconcile_session`),
and stray temporary files of a dead writer are removed then. Randomness: the session seed seeds the rig
(simulated devices re-seed per iteration from it) and each iteration's candidate choice (`iteration_rng`),
so iteration k of a resumed session is iteration k of an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import secrets
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.collect.policies import GripPolicy, policy_by_name
from clothcli.collect.procedure import IterationContext, PerceptionSettings, recover, run_iteration
from clothcli.errors import ClothError, DeviceError
from clothcli.rig.config import DEFAULT_RIG_PATH, RigConfig, load_rig
from clothcli.rig.registry import Rig, build_rig
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog, make_session_id
from clothcli.store.check import settle_temp
from clothcli.store.recording import (
    IterationRecord,
    frame_count,
    is_partial,
    iteration_filename,
    read_iteration,
    write_iteration_file,
)

CHOICE_STREAM = 0xC0_11EC7  # separates the candidate choice from the simulator's streams
DEFAULT_GARMENT_SEED = 0  # the simulated wardrobe `clothcli collect` draws an unknown garment from
from clothcli.collect.options import DEFAULT_ITERATIONS  # noqa: E402,F401  (the paper: 6616 over 153 garments)


class StopRequest:
    """Set from a signal handler (or another process, see `event`): the loop finishes the iteration in
    flight, then stops."""

    def __init__(self, event: Any = None) -> None:
        self._requested = False
        self.event = event  # a multiprocessing Event shared with a dataset's parent process, or None
        self.in_flight = False  # an iteration is running (only then can a second Ctrl-C abandon one)

    def request(self) -> None:
        self._requested = True
        if self.event is not None:
            self.event.set()

    @property
    def requested(self) -> bool:
        return self._requested or (self.event is not None and self.event.is_set())


@dataclass
class SessionCounts:
    done: int = 0
    contact: int = 0
    no_contact: int = 0
    slipped: int = 0
    faults: int = 0
    frames: int = 0
    consecutive_faults: int = 0
    last_fault: str = ""

    def add(self, outcome: str, contact: bool, n_frames: int, fault_reason: str = "") -> None:
        self.done += 1
        self.frames += n_frames
        if outcome == "fault":
            self.faults += 1
            self.consecutive_faults += 1
            self.last_fault = fault_reason
            return
        self.consecutive_faults = 0
        self.contact += int(contact)
        self.slipped += int(outcome == "slipped")
        self.no_contact += int(outcome == "no_contact")

    @property
    def contact_rate(self) -> float:
        return self.contact / self.done if self.done else 0.0


@dataclass(frozen=True)
class SessionPlan:
    garment_id: int
    session_id: str
    seed: int
    planned_iterations: int
    rig_path: str
    policy: str = "random"
    device_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)  # stored in the session's config (e.g. dataset seed)

    def config_json(self, garment_seed: int | None) -> dict[str, Any]:
        return {"rig_path": self.rig_path, "policy": self.policy, "garment_seed": garment_seed,
                "device_overrides": self.device_overrides, **self.extra}


@dataclass
class SessionResult:
    plan: SessionPlan
    start_index: int
    counts: SessionCounts
    status: str  # 'finished', 'interrupted', 'aborted'
    sensor_id: str
    message: str = ""
    abandoned_iteration: int | None = None  # an iteration given up mid-flight (second Ctrl-C)

    @property
    def resume_command(self) -> str:
        return f"clothcli collect --garment {self.plan.garment_id} --resume {self.plan.session_id}"


Event = Callable[[str, dict[str, Any]], None]
RecordHook = Callable[[IterationRecord], bool]  # sees each record before it is stored; True: stop after storing


def iteration_rng(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), CHOICE_STREAM, int(index)])


def apply_device_overrides(config: RigConfig, overrides: dict[str, dict[str, Any]]) -> RigConfig:
    """The rig with some device parameters replaced (e.g. a lower GelSight resolution for a benchmark set)."""
    if not overrides:
        return config
    devices = dict(config.devices)
    for kind, params in overrides.items():
        spec = devices[kind]
        devices[kind] = dataclasses.replace(spec, params={**spec.params, **params})
    return dataclasses.replace(config, devices=devices)


def prepare_garment(catalog: Catalog, config: RigConfig, garment_id: int,
                    garment_seed: int = DEFAULT_GARMENT_SEED) -> int | None:
    """Make sure the garment is in the catalog; on the simulated rig create it from the generator.

    Returns the simulator's garment seed (None on a real rig). A new simulated garment gets its true
    labels as kind 'sim_truth', author 'simulator' (a person's labels always take precedence).
    """
    known = catalog.garment(garment_id)
    if not config.is_simulated:
        if known is None:
            catalog.ensure_garment(garment_id, source="real")
        return None
    if known is not None and known["source"] != "sim":
        raise ClothError(f"garment {garment_id} is a {known['source']} garment; the simulated rig "
                         f"({config.path}) can only collect simulated garments")
    seed = int(known["sim_seed"]) if known is not None and known["sim_seed"] is not None else int(garment_seed)
    if "sim_truth" not in catalog.label_kinds(garment_id):
        from clothcli.sim.garments import generate_garment  # the simulator only where a sim rig is used

        garment = generate_garment(seed, garment_id)
        catalog.ensure_garment(garment_id, source="sim", name=f"{garment.textile} #{garment_id}", sim_seed=seed)
        catalog.set_labels(garment_id, garment.labels, load_schema(), kind="sim_truth", author="simulator")
    return seed


def new_plan(garment_id: int, iterations: int, rig_path: str | Path | None = None, seed: int | None = None,
             policy: str = "random", device_overrides: dict[str, dict[str, Any]] | None = None,
             extra: dict[str, Any] | None = None) -> SessionPlan:
    if iterations <= 0:
        raise ClothError(f"--iterations must be at least 1, got {iterations}")
    policy_by_name(policy)
    return SessionPlan(
        garment_id=int(garment_id), session_id=make_session_id(garment_id, "collect"),
        seed=int(seed) if seed is not None else secrets.randbelow(2**31),
        planned_iterations=int(iterations), policy=policy,
        rig_path=str(Path(rig_path).resolve() if rig_path else DEFAULT_RIG_PATH),
        device_overrides=device_overrides or {}, extra=extra or {},
    )


def resume_plan(catalog: Catalog, session_id: str, garment_id: int, iterations: int | None = None) -> SessionPlan:
    """The stored plan of a session to continue: same seed, rig and policy."""
    row = catalog.session(session_id)
    if row is None:
        raise ClothError(f"no session {session_id!r} in the catalog at {catalog.root}")
    if row["kind"] != "collect":
        raise ClothError(f"session {session_id} is a {row['kind']} session, not a collect session")
    if int(row["garment_id"]) != int(garment_id):
        raise ClothError(f"session {session_id} is on garment {row['garment_id']}, not garment {garment_id}")
    config = row["config"]
    planned = int(iterations) if iterations is not None else int(row["planned_iterations"] or DEFAULT_ITERATIONS)
    extra = {k: v for k, v in config.items() if k not in ("rig_path", "policy", "garment_seed", "device_overrides")}
    return SessionPlan(
        garment_id=int(garment_id), session_id=session_id, seed=int(row["seed"]), planned_iterations=planned,
        rig_path=str(config.get("rig_path") or DEFAULT_RIG_PATH), policy=str(config.get("policy", "random")),
        device_overrides=dict(config.get("device_overrides") or {}), extra=extra,
    )


def reconcile_session(catalog: Catalog, garment_id: int, session_id: str) -> int:
    """Index finished files of the session that lack a row (killed between the rename and the COMMIT) and
    settle dead writers' temporary files (store/check.py: `settle_temp`). Returns how many files were indexed."""
    folder = catalog.session_dir(garment_id, session_id)
    if not folder.is_dir():
        return 0
    for path in sorted(folder.iterdir()):
        if is_partial(path):
            settle_temp(catalog, path)
    indexed = {row.iteration_index for row in catalog.iterations(session_id=session_id)}
    added = 0
    for path in sorted(folder.iterdir()):
        if path.suffix != ".h5" or path.name.startswith("."):
            continue
        rec = read_iteration(path, frames=False)
        if rec.session_id == session_id and rec.iteration_index not in indexed:
            catalog.add_iteration(rec, path, n_frames=frame_count(path))
            added += 1
    return added


def store_iteration(catalog: Catalog, rec: IterationRecord) -> Path:
    """Write the iteration's file and index it through the store's one commit (`Catalog.commit_iteration`)."""
    final = catalog.session_dir(rec.garment_id, rec.session_id) / iteration_filename(rec.iteration_index)
    catalog.commit_iteration(rec, final, lambda tmp: write_iteration_file(tmp, rec))
    return final


def _counts_so_far(catalog: Catalog, session_id: str) -> SessionCounts:
    counts = SessionCounts()
    for row in catalog.iterations(session_id=session_id):
        counts.add(row.outcome, row.contact, row.n_frames)
    counts.consecutive_faults = 0
    return counts


def run_loop(rig: Rig, catalog: Catalog, plan: SessionPlan, start_index: int, policy: GripPolicy, sensor_id: str,
             counts: SessionCounts, stop: StopRequest, on_event: Event | None = None,
             settings: PerceptionSettings | None = None, on_record: RecordHook | None = None) -> SessionResult:
    """Iterations `start_index` … planned−1 on a connected rig; stops on request or after too many faults.

    `on_record` (closed-loop exploration) may add attrs to each record before its file is written, and
    ends the session, as finished, by returning True.
    """
    ctx = IterationContext(plan.garment_id, plan.session_id, sensor_id, policy, settings or PerceptionSettings())
    max_faults = rig.config.procedure.max_consecutive_faults
    emit = on_event or (lambda kind, payload: None)
    index = start_index
    try:
        for index in range(start_index, plan.planned_iterations):
            if stop.requested:
                return SessionResult(plan, start_index, counts, "interrupted", sensor_id)
            emit("iteration_start", {"index": index})
            stop.in_flight = True
            rig.begin_iteration(index)
            rec = run_iteration(rig, index, ctx, iteration_rng(plan.seed, index))
            enough = bool(on_record(rec)) if on_record is not None else False
            store_iteration(catalog, rec)
            stop.in_flight = False
            counts.add(rec.outcome, rec.contact, rec.n_frames, rec.fault_reason)
            emit("iteration", {"index": index, "record": rec, "counts": counts})
            if counts.consecutive_faults >= max_faults:
                return SessionResult(plan, start_index, counts, "aborted", sensor_id, message=(
                    f"stopped after {counts.consecutive_faults} consecutive device faults "
                    f"(procedure.max_consecutive_faults = {max_faults}); last: {counts.last_fault}"))
            if enough:
                return SessionResult(plan, start_index, counts, "finished", sensor_id)
    except KeyboardInterrupt:
        stop.in_flight = False
        return SessionResult(plan, start_index, counts, "interrupted", sensor_id, abandoned_iteration=index)
    return SessionResult(plan, start_index, counts, "finished", sensor_id)


def collect(catalog: Catalog, plan: SessionPlan, resume: bool = False, stop: StopRequest | None = None,
            on_event: Event | None = None, garment_seed: int = DEFAULT_GARMENT_SEED,
            settings: PerceptionSettings | None = None, kind: str = "collect", policy: GripPolicy | None = None,
            on_record: RecordHook | None = None) -> SessionResult:
    """Run (or continue) a session: garment set-up, rig, session row, loop, final status.

    `kind`, `policy` and `on_record` are for closed-loop exploration ('explore' sessions, a policy object
    such as the depth network, a per-trial stop rule); collection leaves them at their defaults.
    """
    stop = stop or StopRequest()
    config = apply_device_overrides(load_rig(plan.rig_path), plan.device_overrides)
    sim_seed = prepare_garment(catalog, config, plan.garment_id, garment_seed)
    policy = policy or policy_by_name(plan.policy)
    rig = build_rig(config, seed=plan.seed, garment_id=plan.garment_id, garment_seed=sim_seed or 0)
    try:
        rig.connect()
    except DeviceError as exc:
        _disconnect_quietly(rig)
        raise DeviceError(f"cannot connect the rig {config.name}: {exc}") from None
    try:
        sensor_id = str(getattr(rig.tactile, "sensor_id", ""))
        if resume:
            stored = catalog.session(plan.session_id) or {}
            if stored.get("sensor_id") and stored["sensor_id"] != sensor_id:
                raise ClothError(f"session {plan.session_id} was recorded with sensor {stored['sensor_id']}, "
                                 f"the rig now has {sensor_id}; resume it on the same sensor")
            reconcile_session(catalog, plan.garment_id, plan.session_id)
            catalog.set_session_status(plan.session_id, "running")
        else:
            catalog.create_session(plan.session_id, plan.garment_id, kind, config.name, plan.seed, sensor_id,
                                   plan.planned_iterations, plan.config_json(sim_seed))
        problems = recover(rig)  # gripper open, arm straight up to the safe height: a known start
        if problems:
            raise DeviceError(f"cannot bring the rig {config.name} to its start pose: {'; '.join(problems)}")
        start = catalog.next_iteration_index(plan.session_id)
        counts = _counts_so_far(catalog, plan.session_id)
        if on_event:
            on_event("start", {"plan": plan, "start_index": start, "counts": counts, "sensor_id": sensor_id})
        result = run_loop(rig, catalog, plan, start, policy, sensor_id, counts, stop, on_event, settings, on_record)
        catalog.set_session_status(plan.session_id, result.status)
        return result
    finally:
        _disconnect_quietly(rig)


def _disconnect_quietly(rig: Rig) -> None:
    try:
        rig.disconnect()
    except Exception:  # noqa: BLE001 - the session's outcome is already decided
        pass

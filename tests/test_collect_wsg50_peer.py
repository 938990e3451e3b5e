"""A collection session end to end on a rig whose gripper is the loopback WSG 50 peer and whose arm, GelSight and
depth camera are simulated: the peer's fingers are the simulator's World, so the closure the GelSight renders
is the closure the gripper reports, and every width and force in the files crossed the WSG 50 binary protocol.
"""

import socket
from pathlib import Path

import numpy as np
import pytest
import yaml

from clothcli.cli.app import run
from clothcli.collect.policies import policy_by_name
from clothcli.collect.session import SessionCounts, StopRequest, new_plan, run_loop
from clothcli.errors import SafetyError
from clothcli.rig.config import DEFAULT_RIG_PATH, parse_rig
from clothcli.rig.registry import build_rig
from clothcli.rig.wsg50 import Wsg50Gripper
from clothcli.rig.wsg50_protocol import Command
from clothcli.store.catalog import Catalog
from clothcli.store.check import check_dataset
from clothcli.store.recording import read_iteration
from clothcli.testing.peers.finger import WorldFinger
from clothcli.testing.peers.wsg50_peer import Wsg50Peer

HOST = "127.0.0.5"
GARMENT, SEED, ITERATIONS = 4, 19, 3  # a seed whose 3 grips include contacts


def rig_doc(gripper: dict | None, **procedure) -> dict:
    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    if gripper is not None:
        doc["devices"]["gripper"] = gripper
    # the WSG 50 moves at 5 mm/s at the slowest; sim.yaml's 4 mm/s closure would be refused
    doc["procedure"].update({"close_speed_mm_s": 5.0, **procedure})
    # the simulated fingers report the true width and force (no readout noise): the protocol is under test here
    doc["sim"]["readout"] = {"model": "ideal"}
    return doc


def wsg_gripper(peer: Wsg50Peer, **fields) -> dict:
    return {"driver": "wsg50", "host": peer.host, "port": peer.port, **fields}


def run_session(root: Path, doc: dict, peer: Wsg50Peer | None):
    """Build the rig, put the WSG 50 peer's fingers on its World, run the session loop, read the files back."""
    config = parse_rig(doc, str(root / "rig.yaml"))
    rig = build_rig(config, seed=SEED, garment_id=GARMENT)
    if peer is not None:
        peer.finger = WorldFinger(rig.context.shared["world"])  # the World exists once the sim devices are built
    catalog = Catalog.open(root / "data")
    try:
        catalog.ensure_garment(GARMENT, source="real")
        plan = new_plan(GARMENT, ITERATIONS, rig_path=root / "rig.yaml", seed=SEED)
        with rig:
            sensor = rig.tactile.sensor_id
            catalog.create_session(plan.session_id, GARMENT, "collect", config.name, plan.seed, sensor,
                                   plan.planned_iterations, plan.config_json(None))
            result = run_loop(rig, catalog, plan, 0, policy_by_name("random"), sensor, SessionCounts(),
                              StopRequest())
        rows = catalog.iterations(session_id=plan.session_id)
        records = [read_iteration(catalog.iteration_path(row)) for row in rows]
        report = check_dataset(catalog, every_frame=True)
    finally:
        catalog.close()
    return result, records, report


@pytest.fixture(scope="module")
def wsg_session(tmp_path_factory):
    with Wsg50Peer(HOST, 0) as peer:
        result, records, report = run_session(tmp_path_factory.mktemp("wsg"),
                                              rig_doc(wsg_gripper(peer, reply_timeout_s=2.0)), peer)
    return result, records, report, peer


def test_session_over_the_wsg50_peer_writes_valid_iterations(wsg_session):
    result, records, report, peer = wsg_session
    assert result.status == "finished" and result.counts.done == ITERATIONS
    assert report.ok, report.findings
    assert [r.iteration_index for r in records] == list(range(ITERATIONS))
    assert all(r.outcome != "fault" for r in records), [r.fault_reason for r in records]
    contact = [r for r in records if r.outcome == "contact"]
    assert contact, "no contact iteration: the closure never reached the cloth"
    for rec in contact:
        assert rec.n_frames >= 2
        assert rec.gripper_width_mm.shape == rec.gripper_force_n.shape == (rec.n_frames,)
        assert np.all(np.diff(rec.gripper_width_mm) <= 0)  # a closure
        assert rec.gripper_force_n[-1] == pytest.approx(20.0)  # stopped at the procedure's force threshold
        assert np.all(np.diff(rec.frame_time_s) > 0)
    # each GelSight frame of each closure asked the gripper for its width and its force over the wire
    frames = [f.command_id for f in peer.state.frames]
    total_frames = sum(r.n_frames for r in records)
    assert frames.count(Command.GET_OPENING_WIDTH) >= total_frames
    assert frames.count(Command.GET_FORCE) >= total_frames
    assert frames.count(Command.GRASP) == ITERATIONS and frames[-1] == Command.DISCONNECT
    assert peer.state.checksum_errors == 0 and not peer.state.fast_stop


def test_wsg50_protocol_run_equals_the_simulated_gripper_run(wsg_session, tmp_path):
    """Same seed, same World: widths and forces through the WSG 50 frames (float32) equal the sim gripper's."""
    _, wsg_records, _, _ = wsg_session
    _, sim_records, _ = run_session(tmp_path, rig_doc(None), None)
    assert [r.outcome for r in wsg_records] == [r.outcome for r in sim_records]
    for a, b in zip(wsg_records, sim_records, strict=True):
        assert a.n_frames == b.n_frames
        np.testing.assert_array_equal(a.gripper_width_mm, b.gripper_width_mm)
        np.testing.assert_array_equal(a.gripper_force_n, b.gripper_force_n)
        np.testing.assert_allclose(a.frame_time_s, b.frame_time_s, atol=1e-9)
        np.testing.assert_array_equal(a.frames_rgb, b.frames_rgb)


def test_a_closure_too_slow_for_the_wsg50_is_refused_and_recorded_as_a_fault(tmp_path):
    with Wsg50Peer(HOST, 0) as peer:
        doc = rig_doc(wsg_gripper(peer), close_speed_mm_s=4.0, max_consecutive_faults=1)
        result, records, report = run_session(tmp_path, doc, peer)
    assert result.status == "aborted" and report.ok
    assert "speed 4.0 mm/s outside the WSG 50's range [5.0, 420.0]" in records[0].fault_reason
    assert Command.GRASP not in [f.command_id for f in peer.state.frames]


def test_rig_limits_are_enforced_before_the_wsg50_sees_anything(tmp_path):
    with Wsg50Peer(HOST, 0) as peer:
        config = parse_rig(rig_doc(wsg_gripper(peer)), str(tmp_path / "rig.yaml"))
        rig = build_rig(config, seed=SEED, garment_id=GARMENT)
        assert isinstance(rig.gripper._driver, Wsg50Gripper)  # behind the gate
        peer.finger = WorldFinger(rig.context.shared["world"])
        with rig:
            before = len(peer.state.frames)
            with pytest.raises(SafetyError, match="force 60.0 N outside"):
                rig.gripper.start_grasp(5.0, 60.0)  # the rig file allows 40 N; the WSG 50 could do 80
            assert len(peer.state.frames) == before


def test_collect_command_with_the_wsg50_unreachable_is_one_clear_line(tmp_path, capsys):
    with socket.socket() as bound:  # a port that is taken but does not listen: connection refused
        bound.bind((HOST, 0))
        rig = tmp_path / "rig.yaml"
        rig.write_text(yaml.safe_dump(rig_doc({"driver": "wsg50", "host": HOST, "port": bound.getsockname()[1],
                                               "connect_timeout_s": 0.5})))
        code = run(["--data", str(tmp_path / "data"), "collect", "--garment", "1", "--iterations", "1",
                    "--rig", str(rig)])
    err = capsys.readouterr().err.strip()
    assert code != 0
    assert f"WSG 50 at {HOST}:" in err and "cannot connect" in err and "Traceback" not in err

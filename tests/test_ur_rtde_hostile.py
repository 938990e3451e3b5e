"""Hostile UR controllers: each case hung or killed a process that ran ur_rtde directly; with the driver
running ur_rtde in child processes behind per-call deadlines, each ends in one DeviceError line within its
timeout, and this process lives on.

The peers run in this process (ur_rtde runs in the driver's children, so it cannot starve them of the GIL);
each test binds its own 127.0.0.x because RTDE's, the dashboard's and the script port's numbers are fixed.
Timeouts are short (0.6-1 s). Bounds on elapsed time are the deadline plus the start of a child interpreter
(generous: the machine may be loaded); they check that a deadline exists, not how fast anything is.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest
import yaml

from clothcli.cli.app import run
from clothcli.errors import DeviceError
from clothcli.rig.config import Limits, Workspace
from clothcli.rig.protocols import Pose
from clothcli.rig.ur_rtde import RECEIVE_VARIABLES, URArm, URConfig, rtde_preflight
from clothcli.rig.ur_worker import WorkerDied, WorkerTimeout
from clothcli.testing.peers.rtde_peer import RTDEPeer

TIMEOUT_S = 0.8
SLACK_S = 8.0  # a child interpreter's start on a loaded 2-core machine, plus the peer's own threads
WORKSPACE = Workspace((-0.4, 0.4), (-0.45, 0.45), (0.0, 0.4))
LIMITS = Limits(max_speed_m_s=0.25, max_accel_m_s2=1.0, max_grip_force_n=40, max_gripper_speed_mm_s=420,
                max_width_mm=110)


def make_arm(host: str, **kw) -> URArm:
    cfg = URConfig(host=host, frequency_hz=50.0, timeout_s=kw.pop("timeout_s", TIMEOUT_S),
                   control_timeout_s=kw.pop("control_timeout_s", 1.5), **kw)
    return URArm(cfg, WORKSPACE, LIMITS)


def timed(fn) -> tuple[BaseException | None, float]:
    t0 = time.monotonic()
    try:
        fn()
    except DeviceError as exc:
        return exc, time.monotonic() - t0
    return None, time.monotonic() - t0


def one_line(exc: BaseException | None) -> str:
    assert isinstance(exc, DeviceError), exc
    text = str(exc)
    assert "\n" not in text and text.startswith("UR controller")
    return text


def test_a_controller_that_streams_but_never_acknowledges_the_pause():
    with RTDEPeer("127.0.0.51", no_pause_ack=True):
        exc, elapsed = timed(lambda: rtde_preflight("127.0.0.51", 30004, TIMEOUT_S, 125.0, RECEIVE_VARIABLES))
    assert "no answer to the RTDE pause request within 0.8 s" in one_line(exc)
    assert elapsed < TIMEOUT_S + 1.0


def test_a_controller_silent_after_the_preflight_handshake():
    """Without the child, ur_rtde's RTDEReceiveInterface constructor blocks here holding the GIL."""
    with RTDEPeer("127.0.0.52", silent_after=1) as peer:
        arm = make_arm("127.0.0.52")
        exc, elapsed = timed(arm.connect_readonly)
        assert peer.connections == 2  # the pre-flight's, then ur_rtde's
    assert isinstance(exc, WorkerTimeout)
    assert "the RTDE receive interface did not answer within 0.8 s" in one_line(exc)
    assert elapsed < 2 * TIMEOUT_S + SLACK_S
    assert arm.state().mode == "disconnected"


def test_a_malformed_recipe_reply():
    """The recipe reply's size field is below the header size: ur_rtde waits forever in its constructor."""
    with RTDEPeer("127.0.0.53", malformed_recipe_after=1):
        exc, elapsed = timed(make_arm("127.0.0.53").connect_readonly)
    assert "the RTDE receive interface did not answer" in one_line(exc)
    assert elapsed < 2 * TIMEOUT_S + SLACK_S


def test_the_preflight_refuses_a_malformed_recipe_reply_itself():
    with RTDEPeer("127.0.0.54", malformed_recipe_after=0):
        exc, _ = timed(make_arm("127.0.0.54").connect_readonly)
    assert "RTDE output recipe failed (malformed RTDE packet: size 1)" in one_line(exc)


def test_an_undersized_packet_that_aborts_ur_rtde_does_not_take_clothcli_with_it():
    """ur_rtde throws std::length_error on its receive thread: std::terminate, SIGABRT, the process is gone."""
    with RTDEPeer("127.0.0.55", undersized_packet_after=1):
        arm = make_arm("127.0.0.55")
        exc, elapsed = timed(arm.connect_readonly)
    assert isinstance(exc, (WorkerDied, WorkerTimeout)), exc
    text = one_line(exc)
    if isinstance(exc, WorkerDied):
        assert "ur_rtde crashed" in text and "SIGABRT" in text
    assert elapsed < 2 * TIMEOUT_S + SLACK_S
    assert os.getpid() > 0  # still here


def test_a_connection_reset_during_streaming():
    with RTDEPeer("127.0.0.56") as peer:
        arm = make_arm("127.0.0.56")
        arm.connect_readonly()
        try:
            arm.tcp_pose()
            peer.reset_clients()

            def read_until_error():
                deadline = time.monotonic() + TIMEOUT_S + SLACK_S
                while time.monotonic() < deadline:
                    arm.tcp_pose()
                    time.sleep(0.01)

            exc, elapsed = timed(read_until_error)
        finally:
            arm.disconnect()
    text = one_line(exc)
    assert any(s in text for s in ("lost the RTDE connection", "no new RTDE data", "crashed", "did not answer"))
    assert elapsed < 2 * TIMEOUT_S + SLACK_S


def test_a_silent_dashboard_server():
    """The control interface's first step; ur_rtde itself would wait on it without a timeout."""
    with RTDEPeer("127.0.0.57", control=True, dashboard_silent=True):
        arm = make_arm("127.0.0.57")
        exc, elapsed = timed(arm.connect)
    assert "the dashboard server (port 29999) did not answer within 0.8 s" in one_line(exc)
    assert elapsed < 2 * TIMEOUT_S + SLACK_S
    assert arm.state().mode == "disconnected"  # the receive interface was released too


def test_an_arm_in_local_control():
    with RTDEPeer("127.0.0.58", control=True, remote_control=False):
        exc, _ = timed(make_arm("127.0.0.58").connect)
    assert "in local control; switch it to remote control" in one_line(exc)


def test_a_control_script_that_never_starts():
    with RTDEPeer("127.0.0.59", control=True) as peer:
        peer.state.program.never_start = True
        exc, elapsed = timed(make_arm("127.0.0.59", control_timeout_s=1.0).connect)
    assert "RTDE control interface (script upload) did not answer within 1 s" in one_line(exc)
    assert elapsed < TIMEOUT_S + 1.0 + SLACK_S


def test_a_movel_that_never_ends_is_stopped_before_the_error():
    with RTDEPeer("127.0.0.60", control=True) as peer:
        peer.set_tcp_pose([0.1, -0.4, 0.3, 3.14159265358979, 0.0, 0.0])
        arm = make_arm("127.0.0.60")
        arm.connect()
        try:
            peer.state.program.moves_hang = True
            exc, elapsed = timed(lambda: arm.move_linear(Pose(0.1, -0.4, 0.28, 0.0), 0.1, 0.5))
            raised_at = time.monotonic()
            text = one_line(exc)
            assert "moveL to (0.100, -0.400, 0.280) m did not answer within" in text
            assert "stopped the arm (stopl 2 m/s² to port 30003)" in text
            program = peer.state.program
            assert program.commands == [3] and program.stop_scripts == 1
            assert program.stop_script_at_s <= raised_at  # the stop reached the controller before the error
            # deadline: (0.02 m / 0.1 m/s + 0.1/0.5 s ramps) x 1.5 + timeout 0.8 s = 1.4 s
            assert 1.4 <= elapsed < 1.4 + SLACK_S
            with pytest.raises(DeviceError, match="connected receive-only"):  # control is gone until reconnected
                arm.move_linear(Pose(0.1, -0.4, 0.28, 0.0), 0.1, 0.5)
        finally:
            arm.disconnect()


def _rig_file(tmp_path: Path, host: str) -> Path:
    doc = yaml.safe_load((Path(__file__).resolve().parents[1] / "hardware" / "sim.yaml").read_text())
    doc["devices"]["arm"] = {"driver": "ur_rtde", "host": host, "frequency_hz": 50, "timeout_s": 1.0}
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


@pytest.mark.parametrize(("host", "hostility"), [("127.0.0.61", {"silent_after": 1}),
                                                 ("127.0.0.62", {"malformed_recipe_after": 1}),
                                                 ("127.0.0.63", {"undersized_packet_after": 1})])
def test_rig_check_against_a_hostile_arm_ends_with_one_line_and_exit_1(tmp_path, capsys, host, hostility):
    rig = _rig_file(tmp_path, host)
    with RTDEPeer(host, **hostility):
        t0 = time.monotonic()
        code = run(["rig", "check", "--rig", str(rig)])
        elapsed = time.monotonic() - t0
    out = capsys.readouterr().out
    assert code == 1
    arm_lines = [ln for ln in out.splitlines() if ln.strip().startswith("arm")]
    assert arm_lines and "FAILED" in arm_lines[0] and "UR controller" in arm_lines[0]
    assert "Traceback" not in out
    assert elapsed < 2 * 1.0 + SLACK_S + 10.0  # the other three devices are simulated and checked too
    assert sys.exc_info() == (None, None, None)

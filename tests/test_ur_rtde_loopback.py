"""The UR driver with the real ur_rtde library against an RTDE controller peer on loopback.

Each test binds its peer to its own 127.0.0.x (RTDE's port 30004 is fixed). The peer runs in a child
process (the driver runs ur_rtde in children of its own too). With `--control` the peer is a whole
controller for ur_rtde's control interface (dashboard, script port, the control script's registers), so
moveL and stopL go through the real library and move the peer's TCP. Hostile controllers:
tests/test_ur_rtde_hostile.py.
"""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest

from clothcli.errors import DeviceError, SafetyError
from clothcli.rig.config import Limits, Workspace
from clothcli.rig.protocols import Pose
from clothcli.rig.ur_rtde import RECEIVE_VARIABLES, BaseInWorld, URArm, URConfig, rtde_preflight
from clothcli.testing.peers.rtde_peer import PeerProcess, RTDEPeer

START_POSE = "pose 0.1 -0.3 0.3 3.14159265358979 0 0"  # base frame = world frame here, tool down
WORKSPACE = Workspace((-0.4, 0.4), (-0.35, 0.35), (0.0, 0.4))
LIMITS = Limits(max_speed_m_s=0.25, max_accel_m_s2=1.0, max_grip_force_n=40, max_gripper_speed_mm_s=420,
                max_width_mm=110)


def make_arm(host: str, **kw) -> URArm:
    return URArm(URConfig(host=host, frequency_hz=50.0, timeout_s=kw.pop("timeout_s", 1.0), **kw), WORKSPACE, LIMITS)


def wait_for(predicate, timeout_s: float = 3.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_preflight_speaks_rtde_to_the_in_process_peer():
    """The handshake alone is pure Python, so the peer can run in this process; the bytes it saw are checked."""
    with RTDEPeer("127.0.0.11", controller_version=(3, 15, 7, 106)) as peer:
        hello = rtde_preflight("127.0.0.11", 30004, 1.0, None, RECEIVE_VARIABLES)
    assert hello.version == (3, 15, 7, 106)
    assert hello.frequency_hz == 125.0  # a CB3 (major 3) streams at 125 Hz
    assert hello.first_values["robot_mode"] == 7
    assert hello.first_values["actual_TCP_pose"] == pytest.approx([0.1, -0.4, 0.3, 3.14159265, 0.0, 0.0])
    assert [t for t, _ in peer.received] == ["V", "v", "O", "S", "P"]
    assert peer.received[0][1] == b"\x00\x02"  # protocol version 2, u16 big-endian
    assert peer.received[2][1][8:] == b",".join(v.encode() for v in RECEIVE_VARIABLES)


def test_receive_side_through_ur_rtde():
    with PeerProcess("127.0.0.12") as peer:
        peer.command("pose 0.25 -0.30 0.20 3.14159265358979 0 0")  # base frame, tool down, yaw 0
        arm = make_arm("127.0.0.12", base=BaseInWorld(0.1, -0.2, 0.0, 0.0))
        arm.connect_readonly()
        try:
            pose = arm.tcp_pose()
            assert pose.as_array() == pytest.approx([0.35, -0.5, 0.2, 0.0], abs=1e-6)
            state = arm.state()
            assert (state.connected, state.mode, state.protective_stop) == (True, "running", False)
            info = arm.info()
            assert info.version == "controller 5.11.1.108" and info.details["control"] is False
            peer.command("pose 0.0 0.1 0.05 2.221441469 2.221441469 0")  # yaw 90°
            assert wait_for(lambda: abs(arm.tcp_pose().yaw_rad - math.pi / 2) < 1e-6)
        finally:
            arm.disconnect()
        arm.disconnect()  # idempotent


def test_protective_stop_is_reported_and_refuses_motion():
    with PeerProcess("127.0.0.13", options=("--control",)) as peer:
        peer.command(START_POSE)
        arm = make_arm("127.0.0.13")
        arm.connect()
        try:
            peer.command("protective_stop")
            assert wait_for(lambda: arm.state().protective_stop)
            assert arm.state().mode == "protective_stop"
            with pytest.raises(DeviceError, match="refusing to move in state protective_stop"):
                arm.move_linear(Pose(0.1, -0.3, 0.2, 0.0), 0.1, 0.5)
            assert peer.stats()["commands"] == []  # nothing reached the controller
            peer.command("clear_stop")
            assert wait_for(lambda: arm.state().mode == "running")
        finally:
            arm.disconnect()


def test_movel_and_stopl_through_ur_rtde_move_the_controllers_tcp():
    with PeerProcess("127.0.0.20", options=("--control",)) as peer:
        peer.command(START_POSE)
        arm = make_arm("127.0.0.20")
        arm.connect()
        try:
            arm.move_linear(Pose(0.1, -0.3, 0.25, 0.0), 0.1, 0.5)
            # the receive stream (another connection, 50 Hz) shows the arrival a package or two later
            assert wait_for(lambda: abs(arm.tcp_pose().z_m - 0.25) < 1e-6)
            assert arm.tcp_pose().as_array() == pytest.approx([0.1, -0.3, 0.25, 0.0], abs=1e-6)
            arm.stop()
            stats = peer.stats()
            assert stats["commands"] == [3, 33]  # the control script's moveL and stopL
            assert stats["tcp_pose"][:3] == pytest.approx([0.1, -0.3, 0.25])
        finally:
            arm.disconnect()


def test_a_protective_stop_during_a_move_is_reported_as_such():
    """The move starts, the controller stops it halfway: the protective-stop branch of move_linear."""
    with PeerProcess("127.0.0.21", options=("--control",)) as peer:
        peer.command(START_POSE)
        arm = make_arm("127.0.0.21")
        arm.connect()
        try:
            stopper = threading.Timer(0.3, lambda: peer.command("protective_stop"))
            stopper.start()
            with pytest.raises(DeviceError, match=r"protective stop during the move to \(0.100, -0.300, 0.100\) m"):
                arm.move_linear(Pose(0.1, -0.3, 0.1, 0.0), 0.1, 0.5)  # 0.2 m at 0.1 m/s: 2 s
            stopper.join()
            z = peer.stats()["tcp_pose"][2]
            assert 0.1 < z < 0.3  # halted on the way down
        finally:
            arm.disconnect()


def test_out_of_limit_moves_are_refused_before_anything_is_sent():
    with PeerProcess("127.0.0.14"):
        arm = make_arm("127.0.0.14")
        arm.connect_readonly()
        try:
            for target, speed, accel in [(Pose(0.9, 0, 0.2, 0), 0.1, 0.5), (Pose(0, 0, 0.2, 0), 0.5, 0.5),
                                         (Pose(0, 0, 0.2, 0), 0.1, 3.0), (Pose(0, 0, -0.01, 0), 0.1, 0.5),
                                         (Pose(0, 0, 0.2, float("nan")), 0.1, 0.5)]:
                with pytest.raises(SafetyError, match="refused move"):
                    arm.move_linear(target, speed, accel)
        finally:
            arm.disconnect()


def test_a_silent_controller_times_out_instead_of_hanging():
    """A server that accepts and never answers: ur_rtde alone would block forever holding the GIL."""
    server = socket.socket()
    server.bind(("127.0.0.15", 30004))
    server.listen(1)
    accepted: list[socket.socket] = []
    thread = threading.Thread(target=lambda: accepted.append(server.accept()[0]), daemon=True)
    thread.start()
    try:
        arm = make_arm("127.0.0.15", timeout_s=0.3)
        with pytest.raises(DeviceError, match=r"127\.0\.0\.15:30004: no answer to the RTDE protocol version"):
            arm.connect_readonly()
    finally:
        thread.join(timeout=2)
        for sock in accepted + [server]:
            sock.close()


def test_a_controller_that_stops_streaming_is_caught_by_the_stale_timestamp():
    with PeerProcess("127.0.0.16") as peer:
        arm = make_arm("127.0.0.16", timeout_s=0.3)
        arm.connect_readonly()
        try:
            arm.tcp_pose()
            peer.command("silent")
            with pytest.raises(DeviceError, match="no new RTDE data"):
                assert wait_for(lambda: arm.tcp_pose() is None, timeout_s=5.0)
        finally:
            arm.disconnect()


def test_a_dropped_connection_becomes_a_clear_error():
    with PeerProcess("127.0.0.17") as peer:
        arm = make_arm("127.0.0.17")
        arm.connect_readonly()
        try:
            peer.command("drop")
            with pytest.raises(DeviceError, match="lost the RTDE connection"):
                assert wait_for(lambda: arm.tcp_pose() is None, timeout_s=5.0)
            assert arm.state().mode == "disconnected"
        finally:
            arm.disconnect()


def test_nothing_listening_is_a_clear_error():
    with pytest.raises(DeviceError, match=r"127\.0\.0\.18:30004: cannot connect to RTDE"):
        make_arm("127.0.0.18").connect_readonly()


def test_control_interface_without_a_controller_fails_cleanly_and_releases_receive():
    """An RTDE server with no dashboard and no script port: the control pre-flight says which is missing."""
    with PeerProcess("127.0.0.19"):
        arm = make_arm("127.0.0.19")
        with pytest.raises(DeviceError, match=r"cannot reach the dashboard server \(port 29999\)"):
            arm.connect()
        assert arm.state().mode == "disconnected"  # the receive interface was released too

"""The WSG 50 driver against the loopback WSG 50 peer: real TCP, real frames, the peer checks every CRC."""

import socket
import struct
import threading

import pytest
from gripper_rigs import rig_doc

from clothcli.errors import DeviceError, RigConfigError, SafetyError
from clothcli.rig import wsg50_protocol as wsg
from clothcli.rig.config import DeviceSpec, Limits, parse_rig
from clothcli.rig.registry import RigContext, build_device
from clothcli.rig.safety import SafeGripper
from clothcli.rig.wsg50 import Wsg50Gripper
from clothcli.rig.wsg50_protocol import Command, Status
from clothcli.testing.peers.finger import KinematicFinger
from clothcli.testing.peers.wsg50_peer import Wsg50Peer

# 2 s per reply: a loaded 2-core machine can stall the peer's thread for half a second (seen in CI); the
# tests that are about a reply's deadline set their own
REPLY_S = 2.0

HOST = "127.0.0.2"


def make_peer(**kwargs) -> Wsg50Peer:
    kwargs.setdefault("finger", KinematicFinger(object_width_mm=30.0, stiffness_n_per_mm=4.0))
    return Wsg50Peer(HOST, 0, **kwargs).start()


@pytest.fixture
def peer():
    p = make_peer()
    yield p
    p.stop()


@pytest.fixture
def gripper(peer):
    g = Wsg50Gripper(HOST, peer.port, reply_timeout_s=REPLY_S, motion_timeout_s=5.0)
    g.connect()
    yield g
    g.disconnect()


def sent(peer: Wsg50Peer) -> list[int]:
    return [f.command_id for f in peer.state.frames]


def close_until_stopped(g: Wsg50Gripper, max_reads: int = 100_000):
    readings = []
    for _ in range(max_reads):
        readings.append(g.read())
        if not readings[-1].moving:
            return readings
    raise AssertionError("the closure never ended")


def test_connect_reads_identity_and_limits(gripper, peer):
    info = gripper.info()
    assert info.driver == "wsg50" and info.version == "4.0.2"
    assert info.details["stroke_mm"] == 110.0 and info.details["force_n"] == [5.0, 80.0]
    assert info.details["referenced"] is True
    assert sent(peer)[:3] == [Command.GET_SYSTEM_INFO, Command.GET_SYSTEM_LIMITS, Command.GET_SYSTEM_STATE]


def test_grasp_returns_at_once_then_blocks_on_the_object_at_the_force_limit(gripper, peer):
    gripper.move_to(60.0, 400.0)
    gripper.start_grasp(speed_mm_s=100.0, force_limit_n=20.0)
    assert peer.state.pending is not None  # returned while the fingers still move
    readings = close_until_stopped(gripper)
    assert readings[0].moving and readings[0].width_mm > 30.0
    widths = [r.width_mm for r in readings]
    assert widths == sorted(widths, reverse=True)
    last = readings[-1]
    assert last.blocked and last.force_n == pytest.approx(20.0, abs=0.01)
    assert last.width_mm == pytest.approx(25.0, abs=0.01)  # 30 mm object, 4 N/mm, 20 N
    force_limit_frames = [f for f in peer.state.frames if f.command_id == Command.SET_FORCE_LIMIT]
    assert struct.unpack("<f", force_limit_frames[-1].payload)[0] == 20.0
    # every reading went through width, force and state queries; the grasp's final reply did not confuse them
    gripper.release(60.0, 200.0)
    assert gripper.read().width_mm == pytest.approx(60.0)
    assert peer.state.checksum_errors == 0


def test_final_reply_in_the_same_segment_as_pending_is_not_mixed_up():
    """Object wider than the fingers' opening: the grasp ends at once, PENDING and SUCCESS arrive together."""
    p = make_peer(finger=KinematicFinger(width_mm=110.0, object_width_mm=200.0))
    try:
        with Wsg50Gripper(HOST, p.port, reply_timeout_s=REPLY_S) as g:
            g.start_grasp(50.0, 10.0)
            reading = g.read()
            assert not reading.moving and reading.blocked
            assert g._motion is None  # the final status was taken from the queue, not lost
            with pytest.raises(DeviceError, match="obstacle at 110.0 mm"):
                g.move_to(100.0, 100.0)  # still on the object: this pre-position ends E_AXIS_BLOCKED
    finally:
        p.stop()


def test_grasp_on_nothing_is_no_part_found_not_an_error():
    p = make_peer(finger=KinematicFinger(object_width_mm=None))
    try:
        with Wsg50Gripper(HOST, p.port) as g:
            g.move_to(20.0, 400.0)
            g.start_grasp(400.0, 20.0)
            last = close_until_stopped(g)[-1]
            assert last.width_mm == 0.0 and not last.blocked and last.force_n == 0.0
            assert p.state.grasping_state == 2  # NO PART FOUND
    finally:
        p.stop()


def test_preposition_onto_an_obstacle_is_a_clear_error(gripper):
    # a 30 mm object of 4 N/mm: the fingers stall at the 20 N move force limit (move_force_n), 5 mm into it
    with pytest.raises(DeviceError, match="pre-position to 5.0 mm stopped on an obstacle at 25.0 mm"):
        gripper.move_to(5.0, 400.0)


def test_homing_needed_first():
    p = make_peer(referenced=False)
    try:
        with Wsg50Gripper(HOST, p.port) as g:
            with pytest.raises(DeviceError, match="E_NOT_INITIALIZED.*homing"):
                g.move_to(50.0, 100.0)
            g.home()
            g.move_to(50.0, 400.0)
            assert g.read().width_mm == pytest.approx(50.0)
    finally:
        p.stop()


def _limits(**kw) -> Limits:
    doc = {"max_speed_m_s": 0.25, "max_accel_m_s2": 1.0, "max_grip_force_n": 40.0, "max_gripper_speed_mm_s": 420.0,
           "max_width_mm": 110.0, **kw}
    return Limits(**doc)


def test_home_on_connect_references_an_unreferenced_gripper_through_the_gate():
    p = make_peer(referenced=False, finger=KinematicFinger(width_mm=40.0))
    try:
        raw = Wsg50Gripper(HOST, p.port, home_on_connect=True)
        with raw:  # the driver's own connect moves nothing: it only says a homing is due
            assert raw.homing_pending and Command.HOMING not in sent(p)
        with SafeGripper(raw, _limits()) as g:
            assert g.info().details["referenced"] is True and g.read().width_mm == 110.0
        assert Command.HOMING in sent(p) and not raw.homing_pending
    finally:
        p.stop()


def test_home_on_connect_outside_the_limits_is_refused_before_the_fingers_move():
    """A rig whose widest opening is 80 mm: homing would open the WSG 50 to its 110 mm stroke."""
    p = make_peer(referenced=False, finger=KinematicFinger(width_mm=40.0))
    try:
        with pytest.raises(SafetyError, match="refused homing: width 110.0 mm outside"):
            SafeGripper(Wsg50Gripper(HOST, p.port, home_on_connect=True), _limits(max_width_mm=80.0)).connect()
        assert Command.HOMING not in sent(p)
        assert sent(p)[-1] == Command.DISCONNECT  # and the link was released
    finally:
        p.stop()


@pytest.mark.parametrize("status", [Status.E_ACCESS_DENIED, Status.E_RANGE_ERROR, Status.E_CMD_FORMAT_ERROR,
                                    Status.E_OVERRUN, Status.E_INSUFFICIENT_RESOURCES])
def test_error_status_of_a_command_becomes_a_device_error(status):
    p = make_peer(status_override={Command.PREPOSITION: status})
    try:
        with Wsg50Gripper(HOST, p.port) as g:
            with pytest.raises(DeviceError, match=f"preposition failed: {status.name}"):
                g.move_to(50.0, 100.0)
            assert g.read().width_mm == 110.0  # the link is still usable
    finally:
        p.stop()


def test_a_motions_final_error_status_surfaces_in_read():
    p = make_peer(final_status_override={Command.GRASP: Status.E_CMD_ABORTED})
    try:
        with Wsg50Gripper(HOST, p.port, reply_timeout_s=REPLY_S) as g:
            g.start_grasp(400.0, 20.0)
            with pytest.raises(DeviceError, match="grasp failed: E_CMD_ABORTED"):
                close_until_stopped(g)
    finally:
        p.stop()


def test_fast_stop_refuses_motion_until_acknowledged(gripper):
    gripper.start_grasp(5.0, 20.0)
    gripper.fast_stop()
    with pytest.raises(DeviceError, match="E_ACCESS_DENIED"):
        gripper.move_to(50.0, 100.0)
    with pytest.raises(DeviceError, match="FAST STOP"):
        gripper.read()
    gripper.acknowledge_fast_stop()
    gripper.move_to(50.0, 400.0)


def test_stop_aborts_a_running_grasp(gripper, peer):
    gripper.start_grasp(5.0, 20.0)
    gripper.stop()
    first, second = gripper.read(), gripper.read()
    assert not first.moving and first.width_mm == second.width_mm
    gripper.move_to(80.0, 400.0)  # the aborted grasp's E_CMD_ABORTED was not taken for this motion's reply


def test_limits_are_refused_before_anything_is_sent(gripper, peer):
    before = len(peer.state.frames)
    with pytest.raises(SafetyError, match=r"speed 2.0 mm/s outside the WSG 50's range \[5.0, 420.0\]"):
        gripper.start_grasp(2.0, 20.0)
    with pytest.raises(SafetyError, match="force limit 90.0 N"):
        gripper.start_grasp(10.0, 90.0)
    with pytest.raises(SafetyError, match="stroke"):
        gripper.move_to(120.0, 100.0)
    with pytest.raises(SafetyError, match="width nan"):
        gripper.release(float("nan"), 100.0)
    assert len(peer.state.frames) == before


def test_silent_peer_times_out_with_a_clear_error():
    p = make_peer(silent=True)
    try:
        g = Wsg50Gripper(HOST, p.port, reply_timeout_s=0.2)
        with pytest.raises(DeviceError, match=r"no reply to get system info within 0.2 s"):
            g.connect()
        assert g._sock is None  # the socket is released
    finally:
        p.stop()


def test_peer_falling_silent_mid_closure(gripper, peer):
    gripper.start_grasp(5.0, 20.0)
    peer.silent = True
    with pytest.raises(DeviceError, match="silent"):
        gripper.read()
    with pytest.raises(DeviceError, match="not connected"):
        gripper.read()
    gripper.disconnect()  # quiet on a dead link


def test_dropped_connection_then_reconnect_acknowledges_the_fast_stop(gripper, peer):
    gripper.start_grasp(5.0, 20.0)
    peer.drop_clients()
    with pytest.raises(DeviceError, match="closed the connection|connection lost"):
        for _ in range(50):
            gripper.read()
    _wait_for(lambda: peer.state.fast_stop)  # the real gripper's reaction to a lost link
    gripper.connect()
    assert not peer.state.fast_stop
    gripper.move_to(70.0, 400.0)


def test_dropped_connection_after_n_frames():
    p = make_peer(drop_after_frames=4)
    try:
        with Wsg50Gripper(HOST, p.port, reply_timeout_s=REPLY_S) as g:
            with pytest.raises(DeviceError, match="closed the connection"):
                g.read()
    finally:
        p.stop()


def test_fast_stop_with_other_faults_is_not_acknowledged_automatically():
    p = make_peer()
    p.state.fast_stop = True
    try:
        g = Wsg50Gripper(HOST, p.port, ack_fast_stop_on_connect=False)
        with pytest.raises(DeviceError, match="reports FAST STOP"):
            g.connect()
        assert p.state.fast_stop and g._sock is None
    finally:
        p.stop()


def test_disconnect_announces_so_the_gripper_stays_out_of_fast_stop(gripper, peer):
    gripper.disconnect()
    assert sent(peer)[-1] == Command.DISCONNECT
    _wait_for(lambda: peer._client is None)
    assert not peer.state.fast_stop


def test_connection_refused_is_a_clear_error():
    with socket.socket() as s:
        s.bind((HOST, 0))
        port = s.getsockname()[1]  # bound but not listening
        with pytest.raises(DeviceError, match=f"WSG 50 at {HOST}:{port}: cannot connect"):
            Wsg50Gripper(HOST, port, connect_timeout_s=0.5).connect()


def test_a_reply_with_a_bad_checksum_closes_the_link():
    """A peer that garbles its CRC (a raw socket: the loopback peer always answers correctly)."""
    listener = socket.create_server((HOST, 0))
    port = listener.getsockname()[1]

    def serve():
        conn, _ = listener.accept()
        conn.recv(64)
        reply = bytearray(wsg.encode_reply(Command.GET_SYSTEM_INFO, Status.E_SUCCESS, bytes(8)))
        reply[-2] ^= 0x55
        conn.sendall(bytes(reply))
        conn.recv(64)
        conn.close()

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        with pytest.raises(DeviceError, match="failed its checksum"):
            Wsg50Gripper(HOST, port, reply_timeout_s=1.0).connect()
    finally:
        listener.close()
        thread.join(timeout=2)


def test_peer_answers_as_the_manual_says():
    """Raw frames to the peer: CRC check, unknown command, parameter checks, range check."""
    p = make_peer(referenced=False, finger=KinematicFinger(width_mm=20.0))
    try:
        with socket.create_connection((HOST, p.port), timeout=1.0) as s:
            def ask(frame: bytes) -> wsg.Reply:
                s.sendall(frame)
                decoder, frames = wsg.FrameDecoder(), []
                while not frames:
                    frames = decoder.feed(s.recv(256))
                return wsg.parse_reply(frames[0])

            bad = bytearray(wsg.simple(Command.STOP))
            bad[-1] ^= 1
            assert ask(bytes(bad)).status == Status.E_CHECKSUM_ERROR
            assert ask(wsg.encode(0x99)).status == Status.E_CMD_UNKNOWN
            assert ask(wsg.encode(Command.STOP, b"\x00")).status == Status.E_NO_PARAM_EXPECTED
            assert ask(wsg.encode(Command.GRASP, b"\x00")).status == Status.E_CMD_FORMAT_ERROR
            assert ask(wsg.grasp(0.0, 50.0)).status == Status.E_NOT_INITIALIZED
            assert ask(wsg.homing()).status == Status.E_CMD_PENDING
            assert ask(wsg.preposition(50.0, 100.0)).status == Status.E_ALREADY_RUNNING
            assert ask(wsg.set_force_limit(200.0)).status == Status.E_RANGE_ERROR
            assert ask(wsg.query(Command.GET_FORCE, auto_update=True)).status == Status.E_FEATURE_NOT_SUPPORTED
            assert ask(wsg.encode(Command.ACK_FAST_STOP, b"no!")).status == Status.E_CMD_FORMAT_ERROR
            assert p.state.checksum_errors == 1
    finally:
        p.stop()


def test_rig_file_fields(peer):
    config = parse_rig(rig_doc({"driver": "wsg50", "host": HOST, "port": peer.port, "reply_timeout_s": 0.3}))
    g = build_device(config.devices["gripper"], RigContext(config))
    assert isinstance(g, SafeGripper)  # build_device hands out the gated device only
    assert isinstance(g._driver, Wsg50Gripper) and g._driver.port == peer.port and g._driver.reply_timeout_s == 0.3
    for bad, match in (({"port": 1000}, "host: missing"), ({"host": HOST, "speed": 3}, "speed: not a field"),
                       ({"host": HOST, "homing_direction": "up"}, "homing_direction"),
                       ({"host": HOST, "port": 70000}, "port: must be <= 65535")):
        spec = DeviceSpec("gripper", "wsg50", bad)
        with pytest.raises(RigConfigError, match=match):
            build_device(spec, RigContext(config))




def _wait_for(condition, tries: int = 500) -> None:
    event = threading.Event()
    for _ in range(tries):
        if condition():
            return
        event.wait(0.01)
    raise AssertionError("condition never became true")

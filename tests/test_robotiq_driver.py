"""The 2F-85 driver against a pymodbus server holding the gripper's register map, over Modbus TCP on
loopback and over Modbus RTU on a pseudo-terminal pair (a serial cable in software)."""

import socket
import threading

import pytest
from gripper_rigs import rig_doc
from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.framer import FramerType

from clothcli.errors import DeviceError, RigConfigError, SafetyError
from clothcli.rig import robotiq_protocol as rq
from clothcli.rig.config import DeviceSpec, parse_rig
from clothcli.rig.registry import RigContext, build_device
from clothcli.rig.robotiq import Robotiq2F85Gripper
from clothcli.rig.safety import SafeGripper
from clothcli.testing.peers.pty_link import PtyLink
from clothcli.testing.peers.robotiq_server import Robotiq2F85Model, RobotiqModbusServer

HOST = "127.0.0.3"
LIMITS_2F85 = {"max_width_mm": 85.0, "max_gripper_speed_mm_s": 150.0}


def tcp_gripper(port: int, timeout_s: float = 2.0) -> Robotiq2F85Gripper:
    # 2 s per reply: a loaded 2-core machine can stall the peer's thread for half a second (seen in CI),
    # and no test here is about how long a reply may take (the lag under test is 20 ms)
    return Robotiq2F85Gripper(lambda: ModbusTcpClient(HOST, port=port, timeout=timeout_s, retries=0,
                                                      reconnect_delay=0), f"2F-85 at {HOST}:{port}",
                              activation_timeout_s=2.0, motion_timeout_s=3.0)


@pytest.fixture
def server():
    s = RobotiqModbusServer(HOST, 0, model=Robotiq2F85Model(object_width_mm=30.0)).start()
    yield s
    s.stop()


@pytest.fixture
def gripper(server):
    g = tcp_gripper(server.port)
    g.connect()
    yield g
    g.disconnect()


def close_until_stopped(g: Robotiq2F85Gripper):
    readings = []
    for _ in range(20_000):
        readings.append(g.read())
        if not readings[-1].moving:
            return readings
    raise AssertionError("the closure never ended")


def test_activation_then_goto_then_object_detection(gripper, server):
    assert gripper.info().details["activated"] is False
    gripper.home()
    assert gripper.info().details["activated"] is True
    gripper.move_to(60.0, 150.0)
    assert gripper.read().width_mm == pytest.approx(60.0, abs=0.4)
    gripper.start_grasp(speed_mm_s=100.0, force_limit_n=40.0)
    readings = close_until_stopped(gripper)
    assert readings[0].moving
    last = readings[-1]
    assert last.blocked  # gOBJ = 2: stopped on the object while closing
    assert 30.0 - 40.0 / 4.0 - 0.5 < last.width_mm < 30.0  # squeezed into the 30 mm, 4 N/mm object
    assert last.force_n == pytest.approx(40.0, abs=4.0)  # from the motor current, 10 mA steps
    status = rq.GripperStatus.from_registers(server.model.status().registers())
    assert status.object_state == rq.OBJ_CONTACT_CLOSING and status.position_request == 255
    gripper.release(80.0, 150.0)
    assert not gripper.read().blocked


def test_closing_on_nothing_reaches_the_requested_position():
    s = RobotiqModbusServer(HOST, 0, model=Robotiq2F85Model(object_width_mm=None)).start()
    try:
        with tcp_gripper(s.port) as g:
            g.home()
            g.start_grasp(150.0, 20.0)
            last = close_until_stopped(g)[-1]
            assert last.width_mm == 0.0 and not last.blocked
            assert s.model.status().object_state == rq.OBJ_AT_POSITION
    finally:
        s.stop()


def test_move_onto_an_obstacle_is_a_clear_error(gripper):
    gripper.home()
    with pytest.raises(DeviceError, match="move to 5.0 mm stopped on an obstacle"):
        gripper.move_to(5.0, 150.0)


def test_goto_before_activation_is_refused(gripper):
    with pytest.raises(DeviceError, match="not activated; run home"):
        gripper.start_grasp(50.0, 30.0)


def test_fault_byte_becomes_a_clear_error(gripper, server):
    gripper.home()
    server.model.inject_fault(0x0E)
    with pytest.raises(DeviceError, match="fault 0x0E: overcurrent triggered"):
        gripper.read()


def test_stop_halts_the_fingers(gripper):
    gripper.home()
    gripper.start_grasp(20.0, 20.0)
    gripper.stop()
    first, second = gripper.read(), gripper.read()
    assert not first.moving and first.width_mm == second.width_mm


def test_the_same_goto_twice_moves_again(gripper):
    gripper.home()
    gripper.move_to(60.0, 150.0)
    gripper.move_to(80.0, 150.0)
    gripper.move_to(60.0, 150.0)  # rGTO falls and rises so the gripper acts on an unchanged request
    assert gripper.read().width_mm == pytest.approx(60.0, abs=0.4)


def test_outside_the_grippers_ranges_is_refused_before_sending(gripper, server):
    gripper.home()
    before = server.requests
    with pytest.raises(SafetyError, match=r"speed 4.0 mm/s outside the 2F-85's range \[20.0, 150.0\]"):
        gripper.start_grasp(4.0, 20.0)  # the paper's slow closure: the 2F-85 cannot do it
    with pytest.raises(SafetyError, match="force 300.0 N"):
        gripper.start_grasp(50.0, 300.0)
    with pytest.raises(SafetyError, match="stroke"):
        gripper.move_to(90.0, 50.0)
    assert server.requests == before


def test_silent_peer_times_out_without_hanging():
    """A TCP listener that accepts and never answers: a gateway whose gripper is unplugged."""
    listener = socket.create_server((HOST, 0))
    conns = []
    thread = threading.Thread(target=lambda: conns.append(listener.accept()), daemon=True)
    thread.start()
    try:
        g = tcp_gripper(listener.getsockname()[1], timeout_s=0.2)
        with pytest.raises(DeviceError, match="no answer reading the command registers"):
            g.connect()
        assert g._client is None
    finally:
        listener.close()
        for conn, _ in conns:
            conn.close()


def test_server_stopped_mid_session(gripper, server):
    gripper.home()
    server.stop()
    with pytest.raises(DeviceError, match="no answer"):
        gripper.read()


def test_nothing_listening_is_a_clear_error():
    with socket.socket() as s:
        s.bind((HOST, 0))
        with pytest.raises(DeviceError, match="cannot connect"):
            tcp_gripper(s.getsockname()[1]).connect()


def test_modbus_rtu_over_a_serial_line():
    with PtyLink() as link:
        server = RobotiqModbusServer(transport="rtu", serial_port=link.paths[0],
                                     model=Robotiq2F85Model(object_width_mm=20.0)).start()
        try:
            config = parse_rig(rig_doc({"driver": "robotiq", "transport": "rtu", "serial": link.paths[1],
                                         "timeout_s": 0.5, "activation_timeout_s": 2.0}, **LIMITS_2F85))
            g = build_device(config.devices["gripper"], RigContext(config))
            assert isinstance(g, SafeGripper) and "Modbus RTU" in g._driver.where
            with g:
                g.home()
                g.start_grasp(150.0, 30.0)
                last = close_until_stopped(g)[-1]
                assert last.blocked and last.width_mm < 20.0
        finally:
            server.stop()


def test_rtu_with_nothing_on_the_line_times_out():
    with PtyLink() as link:
        g = Robotiq2F85Gripper(lambda: ModbusSerialClient(link.paths[1], framer=FramerType.RTU, baudrate=115200,
                                                          timeout=0.2, retries=0), "2F-85 on pty")
        with pytest.raises(DeviceError, match="no answer"):
            g.connect()


def test_rig_file_fields(server):
    gripper = {"driver": "robotiq", "transport": "tcp", "host": HOST, "port": server.port}
    config = parse_rig(rig_doc(gripper, **LIMITS_2F85))
    g = build_device(config.devices["gripper"], RigContext(config))
    with g:
        assert g.info().details["unit"] == 9
    for bad, match in (({"transport": "usb"}, "transport: expected rtu or tcp"),
                       ({"transport": "rtu"}, "serial: missing"),
                       ({"transport": "tcp", "host": HOST, "device_id": 300}, "device_id"),
                       ({"transport": "tcp", "host": HOST, "position_open": 240}, "position_closed"),
                       ({"transport": "tcp", "host": HOST, "slave": 9}, "slave: not a field")):
        with pytest.raises(RigConfigError, match=match):
            build_device(DeviceSpec("gripper", "robotiq", bad), RigContext(config))


# --- a gripper whose status registers lag its commands by 20 ms, as a real 2F-85's may --------------------

@pytest.fixture
def lagging():
    s = RobotiqModbusServer(HOST, 0, model=Robotiq2F85Model(object_width_mm=30.0, status_lag_s=0.02)).start()
    g = tcp_gripper(s.port)
    g.connect()
    yield g, s
    g.disconnect()
    s.stop()


def test_lagging_status_a_second_move_after_an_obstacle_waits_for_its_own_status(lagging):
    """The same target again after the obstacle is gone: the old gOBJ 'contact' must not answer for it."""
    gripper, server = lagging
    gripper.home()
    with pytest.raises(DeviceError, match="move to 5.0 mm stopped on an obstacle"):
        gripper.move_to(5.0, 150.0)
    server.model.finger.object_width_mm = None  # the obstacle is taken away
    gripper.move_to(5.0, 150.0)
    assert gripper.read().width_mm == pytest.approx(5.0, abs=0.4)
    assert not server.model.finger.sample().moving  # returned once the fingers arrived, not before


def test_lagging_status_home_on_an_active_gripper_waits_for_the_new_activation(lagging):
    gripper, server = lagging
    gripper.home()
    gripper.home()  # the old gSTA = 3 must not end the second activation at once
    assert server.model.activation == rq.STA_ACTIVE
    gripper.move_to(60.0, 150.0)  # no fault 0x05 (action delayed: activation not complete)
    assert gripper.read().width_mm == pytest.approx(60.0, abs=0.4)


def test_lagging_status_grasp_release_grasp(lagging):
    gripper, server = lagging
    gripper.home()
    for _ in range(2):
        gripper.move_to(60.0, 150.0)
        gripper.start_grasp(100.0, 40.0)
        readings = close_until_stopped(gripper)
        assert readings[0].moving and readings[-1].blocked and readings[-1].width_mm < 30.0
        assert not server.model.finger.sample().moving  # the closure really ended
        gripper.release(80.0, 150.0)
        assert gripper.read().width_mm == pytest.approx(80.0, abs=0.4)

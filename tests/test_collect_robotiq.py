"""`collect` on a rig whose gripper is a fresh (never activated) Robotiq 2F-85: the loopback Modbus server.

A 2F-85 takes no goto until it has been activated, and nothing but `home()` activates it. So connecting a rig
activates a gripper that needs it (`home_on_connect`, default true), through the safety gate, and `rig check`,
which moves nothing, does not.
"""

from __future__ import annotations

import numpy as np
import yaml

from clothcli.cli.app import run
from clothcli.rig import robotiq_protocol as rq
from clothcli.rig.config import DEFAULT_RIG_PATH
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration
from clothcli.testing.peers.robotiq_server import Robotiq2F85Model, RobotiqModbusServer

HOST = "127.0.0.6"


def robotiq_rig(path, port: int, **gripper) -> None:
    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    doc["devices"]["tactile"].update(width=160, height=120)
    doc["devices"]["gripper"] = {"driver": "robotiq", "transport": "tcp", "host": HOST, "port": port,
                                 "timeout_s": 0.5, "activation_timeout_s": 2.0, **gripper}
    doc["limits"].update(max_width_mm=85.0, max_gripper_speed_mm_s=150.0)  # the 2F-85's stroke and top speed
    doc["procedure"].update(close_speed_mm_s=20.0)  # the 2F-85's slowest closure
    path.write_text(yaml.safe_dump(doc))


def test_collect_activates_a_fresh_robotiq_on_connect(tmp_path):
    server = RobotiqModbusServer(HOST, 0, model=Robotiq2F85Model(object_width_mm=30.0)).start()
    try:
        assert server.model.activation == rq.STA_RESET  # fresh from power-up
        rig = tmp_path / "rig.yaml"
        robotiq_rig(rig, server.port)
        code = run(["--data", str(tmp_path / "data"), "collect", "--garment", "1", "--iterations", "1",
                    "--rig", str(rig)])
        assert code == 0
        assert server.model.activation == rq.STA_ACTIVE
    finally:
        server.stop()
    catalog = Catalog.open(tmp_path / "data")
    try:
        records = [read_iteration(catalog.iteration_path(row)) for row in catalog.iterations()]
    finally:
        catalog.close()
    assert len(records) == 1
    assert records[0].outcome != "fault", records[0].fault_reason  # before: "not activated; run home"
    assert records[0].n_frames > 0 and np.all(records[0].gripper_width_mm <= 85.0)  # the 2F-85's widths


def test_home_on_connect_false_leaves_it_to_the_user(tmp_path, capsys):
    server = RobotiqModbusServer(HOST, 0, model=Robotiq2F85Model(object_width_mm=30.0)).start()
    try:
        rig = tmp_path / "rig.yaml"
        robotiq_rig(rig, server.port, home_on_connect=False)
        run(["--data", str(tmp_path / "data"), "collect", "--garment", "1", "--iterations", "1",
             "--rig", str(rig)])
        assert server.model.activation == rq.STA_RESET
    finally:
        server.stop()


def test_rig_check_moves_nothing_even_when_a_homing_is_due(tmp_path, capsys):
    server = RobotiqModbusServer(HOST, 0, model=Robotiq2F85Model(object_width_mm=30.0)).start()
    try:
        rig = tmp_path / "rig.yaml"
        robotiq_rig(rig, server.port)
        assert run(["--data", str(tmp_path / "data"), "rig", "check", "--rig", str(rig)]) == 0
        assert server.model.activation == rq.STA_RESET  # not activated: activation moves the fingers
        assert "not activated" in " ".join(capsys.readouterr().out.split())
    finally:
        server.stop()

"""`clothcli rig check` and `clothcli calibrate gelsight` against the loopback peers: the RTDE controller
peer (ur_rtde's real receive interface), F1's WSG 50 peer and Robotiq Modbus server, a video file as the
GelSight and a replayed depth recording. A rig file has one gripper, so the WSG 50 and the Robotiq are
checked as two rig files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from clothcli.cli.app import run
from clothcli.rig.check import check_rig
from clothcli.rig.config import load_rig
from clothcli.rig.replay import write_camera_file, write_depth_png
from clothcli.testing.peers.finger import KinematicFinger
from clothcli.testing.peers.robotiq_server import RobotiqModbusServer
from clothcli.testing.peers.rtde_peer import PeerProcess
from clothcli.testing.peers.wsg50_peer import Wsg50Peer

HARDWARE = Path(__file__).resolve().parents[1] / "hardware"
H, W = 48, 64


class RecordingFinger(KinematicFinger):
    """The peer's kinematic fingers, with a log of the positioning requests they got."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.requests: list[float] = []

    def position(self, target_width_mm, speed_mm_s, force_limit_n):
        self.requests.append(round(target_width_mm, 3))
        super().position(target_width_mm, speed_mm_s, force_limit_n)


def write_sources(tmp_path: Path) -> None:
    writer = cv2.VideoWriter(str(tmp_path / "gelsight.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (W, H))
    for i in range(6):
        writer.write(np.full((H, W, 3), 60 + 10 * i, np.uint8))
    writer.release()
    (tmp_path / "depth").mkdir()
    for i in range(2):
        write_depth_png(tmp_path / "depth" / f"{i:03d}.png", np.full((42, 51), 0.95 + 0.01 * i, np.float32))
    write_camera_file(tmp_path / "depth", np.array([[36.5, 0, 25.5], [0, 36.5, 21], [0, 0, 1]]), np.eye(4))


def write_rig(tmp_path: Path, arm: dict, gripper: dict, name: str = "loopback") -> Path:
    doc = yaml.safe_load((HARDWARE / "sim.yaml").read_text())
    doc["name"] = name
    doc["devices"] = {
        "arm": arm,
        "gripper": gripper,
        "tactile": {"driver": "opencv", "source": "gelsight.avi", "sensor_id": "gel-loop", "width": W, "height": H,
                    "fps": 30.0, "timeout_s": 1.0},
        "depth": {"driver": "replay", "frames": "depth"},
    }
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def ur_arm(host: str) -> dict:
    return {"driver": "ur_rtde", "host": host, "frequency_hz": 50, "timeout_s": 1.0}


def wsg_gripper(peer: Wsg50Peer) -> dict:
    return {"driver": "wsg50", "host": peer.host, "port": peer.port, "connect_timeout_s": 0.5,
            "reply_timeout_s": 0.5}


def flat(text: str) -> str:
    return " ".join(text.split())


def test_wsg50_rig_every_device_works_and_nothing_moves(tmp_path, capsys):
    write_sources(tmp_path)
    finger = RecordingFinger(width_mm=60.0)
    with PeerProcess("127.0.0.21"), Wsg50Peer("127.0.0.22", finger=finger) as wsg:
        rig = write_rig(tmp_path, ur_arm("127.0.0.21"), wsg_gripper(wsg))
        code = run(["--data", str(tmp_path), "rig", "check", "--rig", str(rig)])
    out = flat(capsys.readouterr().out)
    assert code == 0, out
    assert out.count("works") == 4
    assert "arm ur_rtde ok controller 5.11.1.108: receive-only (no control); state running" in out
    assert "gripper wsg50 ok" in out and "width 60.0 mm, force 0.0 N" in out
    assert "sensor gel-loop: 64x48 RGB frames" in out
    assert "depth replay ok 51x42 depth, 100% valid, 0.95-0.95 m" in out
    assert finger.requests == []  # no --move: the gripper got no motion command


def test_robotiq_rig_every_device_works(tmp_path):
    write_sources(tmp_path)
    with PeerProcess("127.0.0.23"), RobotiqModbusServer("127.0.0.24") as server:
        gripper = {"driver": "robotiq", "transport": "tcp", "host": server.host, "port": server.port,
                   "timeout_s": 0.5}
        reports = check_rig(load_rig(write_rig(tmp_path, ur_arm("127.0.0.23"), gripper, "robotiq")))
    assert [(r.kind, r.ok) for r in reports] == [("arm", True), ("gripper", True), ("tactile", True),
                                                 ("depth", True)], [r.error for r in reports]
    assert reports[1].driver == "robotiq" and "width" in reports[1].summary


def test_a_stopped_gripper_peer_fails_alone(tmp_path, capsys):
    write_sources(tmp_path)
    with PeerProcess("127.0.0.25"):
        wsg = Wsg50Peer("127.0.0.26").start()
        rig = write_rig(tmp_path, ur_arm("127.0.0.25"), wsg_gripper(wsg))
        wsg.stop()
        code = run(["--data", str(tmp_path), "rig", "check", "--rig", str(rig)])
    captured = capsys.readouterr()
    out, err = flat(captured.out), flat(captured.err)
    assert code == 1
    assert "gripper wsg50 FAILED WSG 50 at 127.0.0.26" in out
    assert out.count("works") == 3 and out.count("failed") == 1
    assert "rig check: 1 of 4 devices failed (gripper)" in err
    assert "Traceback" not in captured.err


def test_a_stopped_rtde_peer_fails_the_arm_alone(tmp_path):
    write_sources(tmp_path)
    with Wsg50Peer("127.0.0.28") as wsg:
        peer = PeerProcess("127.0.0.27").start()
        peer.stop()
        reports = check_rig(load_rig(write_rig(tmp_path, ur_arm("127.0.0.27"), wsg_gripper(wsg))))
    assert [r.ok for r in reports] == [False, True, True, True]
    assert "UR controller 127.0.0.27:30004: cannot connect to RTDE" in reports[0].error


def test_a_protective_stop_fails_the_arm_with_the_reason(tmp_path):
    write_sources(tmp_path)
    with PeerProcess("127.0.0.29") as peer, Wsg50Peer("127.0.0.30") as wsg:
        peer.command("protective_stop")
        reports = check_rig(load_rig(write_rig(tmp_path, ur_arm("127.0.0.29"), wsg_gripper(wsg))))
    assert "arm in protective_stop: clear it on the pendant" in reports[0].error
    assert [r.ok for r in reports[1:]] == [True, True, True]


def test_move_makes_small_moves_of_the_ur_arm_and_the_gripper(tmp_path):
    """--move: the arm goes 10 mm up and back through ur_rtde's control interface (the loopback controller's
    TCP moves), the gripper 5 mm and back."""
    write_sources(tmp_path)
    finger = RecordingFinger(width_mm=60.0)
    with PeerProcess("127.0.0.31", options=("--control",)) as ur, Wsg50Peer("127.0.0.32", finger=finger) as wsg:
        ur.command("pose 0.1 -0.3 0.2 3.14159265358979 0 0")
        reports = check_rig(load_rig(write_rig(tmp_path, ur_arm("127.0.0.31"), wsg_gripper(wsg))), move=True)
        stats = ur.stats()
    assert finger.requests == [65.0, 60.0]
    assert reports[1].ok and "moved to 65.0 mm and back" in reports[1].summary
    assert reports[0].ok and "moved 10 mm and back" in reports[0].summary, reports[0].error
    assert stats["commands"] == [3, 3] and stats["tcp_pose"][2] == pytest.approx(0.2)
    assert reports[2].ok and reports[3].ok


def test_move_with_a_simulated_arm(tmp_path):
    write_sources(tmp_path)
    with Wsg50Peer("127.0.0.33") as wsg:
        reports = check_rig(load_rig(write_rig(tmp_path, {"driver": "sim"}, wsg_gripper(wsg))), move=True)
    assert reports[0].ok and "moved 10 mm and back" in reports[0].summary


def test_calibrate_gelsight_records_the_background(tmp_path, capsys):
    write_sources(tmp_path)
    rig = write_rig(tmp_path, {"driver": "sim"}, {"driver": "sim"})
    args = ["--data", str(tmp_path), "calibrate", "gelsight", "--rig", str(rig), "--frames", "3"]
    assert run(args) == 0
    out = tmp_path / "calibration" / "gel-loop_background.png"
    background = cv2.imread(str(out))
    assert background.shape == (H, W, 3)
    assert abs(float(background.mean()) - 70.0) < 4  # mean of frames 60, 70, 80 (MJPG is lossy)
    before = out.read_bytes()
    assert run(args) == 1  # refuses to replace it silently
    assert "exists; pass --force" in flat(capsys.readouterr().err)
    assert out.read_bytes() == before
    assert run(args + ["--force", "--out", str(tmp_path / "bg2.png")]) == 0
    assert (tmp_path / "bg2.png").exists()


def test_calibrate_with_a_dead_source_is_one_line(tmp_path, capsys):
    write_sources(tmp_path)
    (tmp_path / "gelsight.avi").write_bytes(b"")
    rig = write_rig(tmp_path, {"driver": "sim"}, {"driver": "sim"})
    assert run(["--data", str(tmp_path), "calibrate", "gelsight", "--rig", str(rig)]) == 1
    err = flat(capsys.readouterr().err)
    assert "GelSight gel-loop" in err and "Traceback" not in err
    assert not (tmp_path / "calibration").exists()

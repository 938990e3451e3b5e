"""Rig files: the shipped ones load, and a malformed one is refused with the field and the reason,
at load time for fields every driver shares, at build time (before any device opens) for a driver's own."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest
import yaml

from clothcli.cli.app import run
from clothcli.errors import RigConfigError
from clothcli.rig.config import load_rig, parse_rig
from clothcli.rig.registry import RigContext, build_device

HARDWARE = Path(__file__).resolve().parents[1] / "hardware"


@pytest.mark.parametrize("name", ["sim.yaml", "paper_rig.yaml", "realsense_rig.yaml"])
def test_shipped_rig_files_load(name):
    config = load_rig(HARDWARE / name)
    assert set(config.devices) == {"arm", "gripper", "tactile", "depth"}


def test_paper_rig_is_the_papers_hardware():
    config = load_rig(HARDWARE / "paper_rig.yaml")
    drivers = {kind: spec.driver for kind, spec in config.devices.items()}
    assert drivers == {"arm": "ur_rtde", "gripper": "wsg50", "tactile": "opencv", "depth": "replay"}
    assert config.limits.max_width_mm == 110.0  # the WSG 50's stroke
    assert config.devices["tactile"].params["fps"] == 30.0  # the GelSight's 30 Hz
    T = config.devices["depth"].params["T_cam_to_world"]
    assert T[2][3] == pytest.approx(1.06) and T[2][2] == pytest.approx(-0.917060)  # 23.5° tilt


def test_every_device_field_of_the_shipped_rigs_has_a_comment():
    """'each documented field with its unit': every line under devices: carries a # comment."""
    for name in ("paper_rig.yaml", "realsense_rig.yaml"):
        lines = (HARDWARE / name).read_text().splitlines()
        start = lines.index("devices:")
        for line in lines[start + 1:]:
            stripped = line.strip()
            if stripped and not stripped.startswith(("#", "- [")) and not stripped.endswith(":"):
                assert "#" in line, f"{name}: undocumented field: {line!r}"


def paper_doc() -> dict:
    return yaml.safe_load((HARDWARE / "paper_rig.yaml").read_text())


def with_field(path: str, value) -> dict:
    doc = copy.deepcopy(paper_doc())
    *parents, last = path.split(".")
    node = doc
    for key in parents:
        node = node[key]
    node[last] = value
    return doc


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("devices.arm.host", "", "devices.arm.host: expected a host name or IP address"),
        ("devices.arm.host", "192.168.1.10 ", "devices.arm.host: expected a host name"),
        ("devices.gripper.port", 70000, "devices.gripper.port: expected a TCP port 1-65535"),
        ("devices.gripper.port", "1000", "devices.gripper.port: expected a TCP port"),
        ("devices.tactile.fps", 0, "devices.tactile.fps: must be > 0"),
        ("devices.depth.K", [[365, 0, 256], [0, 365, 212]], "devices.depth.K: expected a 3x3 matrix, got shape"),
        ("devices.depth.K", [[-365, 0, 256], [0, 365, 212], [0, 0, 1]], "devices.depth.K: focal lengths"),
        ("devices.depth.T_cam_to_world", [[1, 0, 0], [0, 1, 0], [0, 0, 1]],
         "devices.depth.T_cam_to_world: expected a 4x4"),
        ("devices.depth.T_cam_to_world", [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
         "devices.depth.T_cam_to_world: the upper-left 3x3 block is not a rotation"),
        ("devices.depth.T_cam_to_world", [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]],
         "last row must be"),
        ("devices.depth.T_cam_to_world", [["a", 0, 0, 0]] * 4, "expected a 4x4 matrix of numbers"),
        ("limits.max_speed_m_s", -1, "limits.max_speed_m_s: must be > 0"),
        ("workspace.z_m", [0.4, 0.0], "workspace.z_m: min 0.4 must be below max 0.0"),
    ],
)
def test_malformed_fields_are_refused_at_load(path, value, message):
    with pytest.raises(RigConfigError, match=message.replace("(", r"\(")):
        parse_rig(with_field(path, value), "bad.yaml")


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        ("devices.arm.max_tilt_deg", -1, "devices.arm.max_tilt_deg: must be > 0"),
        ("devices.arm.base_in_world", [0, 0], "devices.arm.base_in_world: expected a mapping"),
        ("devices.tactile.source", None, "devices.tactile.source: expected a camera index"),
        ("devices.tactile.warmup", 3, "devices.tactile.warmup: not a field of driver 'opencv'"),
        ("devices.depth.latest", "yes", "devices.depth.latest: expected true or false"),
    ],
)
def test_malformed_driver_fields_are_refused_before_anything_opens(path, value, message, tmp_path):
    doc = with_field(path, value)
    (tmp_path / "kinect2" / "depth").mkdir(parents=True)
    config = parse_rig(doc, str(tmp_path / "rig.yaml"))
    kind = path.split(".")[1]
    with pytest.raises(RigConfigError, match=message):
        build_device(config.devices[kind], RigContext(config=config))


def test_a_malformed_rig_file_is_one_line_at_the_cli(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(with_field("devices.depth.K", [[1, 2, 3]])))
    assert run(["--data", str(tmp_path), "rig", "check", "--rig", str(bad)]) == 1
    err = capsys.readouterr().err
    assert "devices.depth.K: expected a 3x3 matrix" in " ".join(err.split())
    assert "Traceback" not in err


def test_missing_extra_is_named(tmp_path):
    """pyrealsense2 is not installed in this venv, so the RealSense rig names the extra (skip where it is)."""
    try:
        import pyrealsense2  # noqa: F401
        pytest.skip("pyrealsense2 is installed here")
    except ImportError:
        pass
    config = load_rig(HARDWARE / "realsense_rig.yaml")
    with pytest.raises(RigConfigError, match=r"needs the optional extra: pip install 'clothcli\[realsense\]'"):
        build_device(config.devices["depth"], RigContext(config=config))

"""Drivers registered by name with one frozen config dataclass each: `clothcli rig drivers` lists exactly their
fields (type, unit, default), the README's per-driver YAML blocks are those dataclasses' blocks, a family plugs
in without the registry knowing it, and the runtime (clothcli/rig/) never imports the loopback peers."""

from __future__ import annotations

import ast
import dataclasses
import enum
import inspect
import re
import subprocess
import sys
import types
import typing
from pathlib import Path

import numpy as np
import pytest
import yaml

import clothcli.rig.registry as registry
from clothcli.cli.app import run
from clothcli.cli.common import console
from clothcli.errors import DeviceNotConnectedError, RigConfigError
from clothcli.rig.config import DEFAULT_RIG_PATH, DeviceSpec, parse_rig
from clothcli.rig.driver_config import REQUIRED, describe_config, setting, yaml_block
from clothcli.rig.protocols import DepthCamera, DepthFrame, DeviceInfo
from clothcli.rig.registry import all_drivers, build_rig, parse_device_config, register

ROOT = Path(__file__).resolve().parents[1]
REAL_DRIVERS = {"ur_rtde", "wsg50", "robotiq", "opencv", "realsense", "kinect2", "replay"}


def yaml_name(f: dataclasses.Field) -> str:
    return f.metadata.get("key") or f.name


def expected_type(hint, meta) -> str:
    """The type column, worked out here from the dataclass field on its own."""
    if meta.get("type_text"):
        return meta["type_text"]
    optional = typing.get_origin(hint) in (typing.Union, types.UnionType) and type(None) in \
        typing.get_args(hint)
    base = next(a for a in typing.get_args(hint) if a is not type(None)) if optional else hint
    if meta.get("matrix"):
        text = "3x3 matrix" if meta["matrix"] == "intrinsics" else "4x4 matrix"
    elif isinstance(base, type) and issubclass(base, enum.Enum):
        text = " | ".join(m.name.lower() for m in base)
    elif typing.get_origin(base) is tuple:
        text = f"[{len(typing.get_args(base))} numbers]"
    elif dataclasses.is_dataclass(base):
        text = "mapping"
    else:
        text = {bool: "bool", int: "int", float: "float", str: "str", Path: "path"}[base]
    return text + (" | null" if optional else "")


def default_of(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory() if f.default_factory is not dataclasses.MISSING else REQUIRED


def as_plain(value):
    """A default as YAML would read it back."""
    if dataclasses.is_dataclass(value):
        return {yaml_name(f): getattr(value, f.name) for f in dataclasses.fields(value)}
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, tuple):
        return list(value)
    if hasattr(value, "name") and hasattr(type(value), "__members__"):
        return value.name.lower()
    return value


def listing(capsys, monkeypatch) -> dict[tuple[str, str], list[list[str]]]:
    """`clothcli rig drivers` parsed back: (driver, kind) → its table's rows of cells."""
    monkeypatch.setattr(console, "width", 400)  # one line per row
    assert run(["rig", "drivers"]) == 0
    tables: dict[tuple[str, str], list[list[str]]] = {}
    current = None
    for line in capsys.readouterr().out.splitlines():
        title = re.match(r"^(\w+) \((arm|gripper|tactile|depth)\): ", line)
        if title:
            current = (title.group(1), title.group(2))
            tables[current] = []
        elif line.startswith("│") and current is not None:
            cells = [c.strip() for c in line.strip("│").split("│")]
            if cells[0] != "(no fields)":
                tables[current].append(cells)
    return tables


def test_every_driver_has_a_frozen_config_with_a_documented_field_each():
    drivers = all_drivers()
    assert REAL_DRIVERS | {"sim"} <= {d.name for d in drivers}
    assert {d.kind for d in drivers if d.name == "sim"} == {"arm", "gripper", "tactile", "depth"}
    for entry in drivers:
        cls = entry.config
        assert dataclasses.is_dataclass(cls) and cls.__dataclass_params__.frozen, entry.name
        assert entry.summary, f"{entry.name}: the config class has no docstring"
        for f in dataclasses.fields(cls):
            assert f.metadata.get("doc"), f"{entry.name}.{f.name} has no doc"


def test_rig_drivers_lists_every_field_with_type_unit_and_default(capsys, monkeypatch):
    tables = listing(capsys, monkeypatch)
    assert set(tables) == {(d.name, d.kind) for d in all_drivers()}
    for entry in all_drivers():
        rows = tables[(entry.name, entry.kind)]
        hints = typing.get_type_hints(entry.config)
        fields = dataclasses.fields(entry.config)
        assert [r[0] for r in rows] == [yaml_name(f) for f in fields], entry.name
        for f, (name, type_text, unit, default, meaning) in zip(fields, rows, strict=True):
            assert type_text == expected_type(hints[f.name], f.metadata), (entry.name, name)
            assert unit == f.metadata.get("unit", ""), (entry.name, name)
            assert meaning == f.metadata["doc"], (entry.name, name)
            want = default_of(f)
            if want is REQUIRED:
                assert default == "required", (entry.name, name)
            else:
                assert yaml.safe_load(default) == as_plain(want), (entry.name, name, default)


def readme_blocks() -> list[tuple[str, str, str]]:
    text = (ROOT / "README.md").read_text()
    return [(m.group(1), m.group(2), m.group(0)[len("```yaml\n"):-len("\n```")])
            for m in re.finditer(r"```yaml\n(\w+):\n  driver: (\w+)\n.*?\n```", text, re.S)]


def test_the_readme_blocks_are_the_config_dataclasses(tmp_path):
    blocks = readme_blocks()
    by_name = {d.name: d for d in all_drivers() if not d.simulated}
    assert sorted(name for _, name, _ in blocks) == sorted(REAL_DRIVERS)  # one block per real driver
    (tmp_path / "kinect2" / "depth").mkdir(parents=True)  # the replay block's example folder
    for kind, name, text in blocks:
        entry = by_name[name]
        assert kind == entry.kind
        assert text == yaml_block(entry.kind, entry.name, entry.config), f"README block of {name} is stale"
        # and it is a rig-file block the driver accepts as it stands
        params = {k: v for k, v in yaml.safe_load(text)[kind].items() if k != "driver"}
        parse_device_config(DeviceSpec(kind, name, params), str(tmp_path / "rig.yaml"))


def test_a_minimal_block_gets_the_dataclass_defaults_and_nothing_else(tmp_path):
    """Defaults once: building from only the required fields gives a driver holding exactly the dataclass's
    defaults (no factory, docstring or __init__ supplies others)."""
    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    doc["devices"]["gripper"] = {"driver": "wsg50", "host": "127.0.0.9"}
    doc["devices"]["tactile"] = {"driver": "opencv", "source": str(tmp_path)}
    rig = build_rig(parse_rig(doc, str(tmp_path / "rig.yaml")))
    wsg, gel = rig.gripper._driver, rig.tactile
    assert wsg.config == type(wsg.config)(host="127.0.0.9")
    assert gel.config == type(gel.config)(source=str(tmp_path))
    for row in describe_config(type(wsg.config)):
        if not row.required:
            assert getattr(wsg, row.name) == row.default  # what the driver uses is the dataclass's default
    for driver_class in (type(wsg), type(gel)):
        defaulted = {p.name for p in inspect.signature(driver_class.__init__).parameters.values()
                     if p.default is not inspect.Parameter.empty}
        assert not defaulted & {f.name for f in dataclasses.fields(type(wsg.config))} - {"port"}


# --- a family plugs in like any other ------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class FlatFloorConfig:
    """A depth camera that sees a flat floor (a family this test registers)."""

    distance_m: float = setting(1.0, unit="m", doc="how far the floor is", positive=True)


class FlatFloor:
    def __init__(self, config: FlatFloorConfig):
        self.config, self.is_connected = config, False

    def connect(self) -> None:
        self.is_connected = True

    def disconnect(self) -> None:
        self.is_connected = False

    def info(self) -> DeviceInfo:
        return DeviceInfo("depth", "flat_floor")

    def read(self) -> DepthFrame:
        if not self.is_connected:
            raise DeviceNotConnectedError("flat floor: not connected")
        return DepthFrame(np.full((4, 4), self.config.distance_m, np.float32), np.eye(3), np.eye(4))


@pytest.fixture
def flat_floor():
    register("depth", "flat_floor", FlatFloorConfig)(lambda config, context: FlatFloor(config))
    yield
    registry._DRIVERS.pop(("depth", "flat_floor"))


def test_a_family_registers_by_name_and_the_registry_knows_none(flat_floor):
    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    doc["devices"]["depth"] = {"driver": "flat_floor", "distance_m": 0.8}
    rig = build_rig(parse_rig(doc))
    assert isinstance(rig.depth, DepthCamera)
    assert not rig.config.is_simulated  # one device is not of a simulated family
    with rig:
        assert rig.depth.read().depth_m[0, 0] == pytest.approx(0.8)
    with pytest.raises(RigConfigError, match="devices.depth.distance_m: must be > 0"):
        doc["devices"]["depth"]["distance_m"] = 0
        build_rig(parse_rig(doc))
    with pytest.raises(RigConfigError, match="devices.depth: unknown driver 'flat_ceiling'; known: .*flat_floor"):
        doc["devices"]["depth"] = {"driver": "flat_ceiling"}
        build_rig(parse_rig(doc))
    source = inspect.getsource(registry)
    assert '"sim"' not in source and "clothcli.sim" not in source  # the simulator is a family like this one
    assert "shared[" not in source and "shared.get" not in source  # and its World is its own business
    assert "sim" in registry.families()  # found through the installed entry points


def test_the_simulator_runs_on_its_own_clock_which_stamps_real_readings_too():
    rig = build_rig(parse_rig(yaml.safe_load(DEFAULT_RIG_PATH.read_text())), seed=1, garment_id=3)
    world = rig.context.shared["world"]
    world.clock_s = 123.5
    assert rig.context.clock_s() == 123.5 and rig.config.is_simulated


# --- the peers have their own room ---------------------------------------------------------------------------
def test_no_module_of_the_rig_imports_the_peers():
    for path in sorted((ROOT / "clothcli" / "rig").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else \
                [a.name for a in node.names] if isinstance(node, ast.Import) else []
            assert not any(n.startswith("clothcli.testing") for n in names), f"{path.name} imports {names}"
    assert not (ROOT / "clothcli" / "rig" / "loopback").exists()


@pytest.mark.parametrize("peer", ["wsg50_peer", "robotiq_server", "rtde_peer"])
def test_the_peers_still_run_as_modules(peer):
    result = subprocess.run([sys.executable, "-m", f"clothcli.testing.peers.{peer}", "--help"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 0 and "usage" in result.stdout.lower(), result.stderr


@pytest.mark.parametrize("path", sorted((ROOT / "hardware").glob("*.yaml")), ids=lambda p: p.name)
def test_every_shipped_rig_file_reads_into_its_drivers_configs(path):
    from clothcli.rig.config import load_rig

    config = load_rig(path)
    for spec in config.devices.values():
        try:
            parse_device_config(spec, config.path)
        except RigConfigError as exc:  # the folder an external recorder fills is not shipped
            assert spec.driver == "replay" and "frames: no such folder" in str(exc), exc

"""`clothcli rig find`: what this machine can see, found without opening or moving anything.

This machine has no camera, so the V4L2 search is shown on its own (empty) /sys and on a stand-in sysfs tree
passed by path: the layout the Linux kernel gives a UVC camera (a GelSight Mini: its capture node and its
metadata node under one USB interface, with a /dev/v4l/by-id link), built in a temporary folder because no
real one can be plugged in here. Serial ports are whatever pyserial's list_ports sees on this machine.
"""

from __future__ import annotations

import os
from pathlib import Path

from serial.tools import list_ports

from clothcli.cli.app import run
from clothcli.cli.common import console
from clothcli.rig.find import V4L2_SYSFS, find_serial_ports, find_v4l2


def fake_sysfs(root: Path) -> tuple[Path, Path]:
    """sys/class/video4linux/video{0,1} → a USB interface of a GelSight Mini, and dev/v4l/by-id links."""
    usb = root / "sys" / "devices" / "pci0000:00" / "0000:00:14.0" / "usb1" / "1-2"
    interface = usb / "1-2:1.0"
    for name, value in (("idVendor", "2bdf"), ("idProduct", "0181"), ("manufacturer", "GelSight Inc"),
                        ("product", "GelSight Mini R0B 2DDZ-43PB"), ("serial", "2DDZ-43PB")):
        usb.mkdir(parents=True, exist_ok=True)
        (usb / name).write_text(value + "\n")
    sysfs = root / "sys" / "class" / "video4linux"
    sysfs.mkdir(parents=True)
    for index in (0, 1):
        node = interface / "video4linux" / f"video{index}"
        node.mkdir(parents=True)
        (node / "name").write_text("GelSight Mini R0B 2DDZ-43PB: Ge\n")
        (node / "index").write_text(f"{index}\n")
        os.symlink(os.path.relpath(interface, node), node / "device")
        os.symlink(os.path.relpath(node, sysfs), sysfs / f"video{index}")
    by_id = root / "dev" / "v4l" / "by-id"
    by_id.mkdir(parents=True)
    for index in (0, 1):
        (root / "dev" / f"video{index}").touch()
        os.symlink(f"../../video{index}", by_id / f"usb-GelSight_Inc_GelSight_Mini_R0B_2DDZ-43PB-video-index{index}")
    return sysfs, root / "dev"


def test_a_gelsight_mini_in_a_standin_sysfs_tree(tmp_path):
    sysfs, dev = fake_sysfs(tmp_path)
    frames, metadata = find_v4l2(sysfs, dev)
    stable = str(dev / "v4l" / "by-id" / "usb-GelSight_Inc_GelSight_Mini_R0B_2DDZ-43PB-video-index0")
    assert frames.address == stable and frames.name == "GelSight Mini R0B 2DDZ-43PB: Ge"
    assert "node index 0 (frames)" in frames.details
    assert "USB 2bdf:0181 GelSight Inc GelSight Mini R0B 2DDZ-43PB serial 2DDZ-43PB" in frames.details
    assert f"also {dev / 'video0'}" in frames.details
    assert frames.rig_hint == f"tactile: {{driver: opencv, source: {stable}}}"
    assert "metadata" in metadata.details and metadata.rig_hint == ""  # no frames on a UVC metadata node


def test_a_node_outside_usb_and_without_a_by_id_link(tmp_path):
    sysfs = tmp_path / "video4linux"
    (sysfs / "video3").mkdir(parents=True)
    (sysfs / "video3" / "name").write_text("vivid\n")
    (sysfs / "video3" / "index").write_text("0\n")
    [found] = find_v4l2(sysfs, tmp_path / "dev")
    assert found.address == str(tmp_path / "dev" / "video3") and found.details == "node index 0 (frames)"
    assert find_v4l2(tmp_path / "nothing", tmp_path / "dev") == []


def test_this_machine(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(console, "width", 300)
    assert run(["--data", str(tmp_path), "rig", "find"]) == 0
    out = capsys.readouterr().out
    cameras, ports = find_v4l2(), find_serial_ports()
    assert [p.address for p in ports] == sorted(p.device for p in list_ports.comports())
    for found in cameras + ports:
        assert found.address in out and found.rig_hint in out
    if not cameras and not ports:
        assert "nothing found: no V4L2 camera, no serial port" in out
    if not V4L2_SYSFS.is_dir():
        assert cameras == []
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        assert "RealSense: not searched, pyrealsense2 is not installed" in " ".join(out.split())
    assert "Traceback" not in out

"""`rig find` as a library: the devices this machine can see, found without opening or moving any of them.

- V4L2 cameras from sysfs (`/sys/class/video4linux/video*`: the driver's name for it, its node index, the USB
  vendor, product and serial above it) and their stable names in `/dev/v4l/by-id/`. A GelSight (Fingertip or
  Mini) is a UVC camera and shows here; a UVC camera's second node (index 1) carries metadata, not frames.
- RealSense cameras (name, serial) where pyrealsense2 is installed, and Kinect v2s (serial) where
  pylibfreenect2 is: each asks its library to enumerate, which opens no stream.
- Serial ports (pyserial's `list_ports`), where a Robotiq 2F-85's USB to RS-485 adapter shows.

Each find says what a rig file would say to use it (`rig_hint`). Nothing is written to any device.
"""

from __future__ import annotations

import importlib
import os
from dataclasses import dataclass
from pathlib import Path

V4L2_SYSFS = Path("/sys/class/video4linux")
DEV = Path("/dev")


@dataclass(frozen=True)
class Found:
    kind: str  # "camera (V4L2)", "RealSense", "Kinect v2", "serial port"
    address: str  # what a rig file names it by: /dev/video0, a serial number, /dev/ttyUSB0
    name: str
    details: str = ""
    rig_hint: str = ""  # the rig file's lines that would use it


@dataclass(frozen=True)
class Search:
    """What one kind of search found, or why it could not look."""

    what: str
    found: list[Found]
    skipped: str = ""  # e.g. "pyrealsense2 is not installed (pip install 'clothcli[realsense]')"


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8", errors="replace").strip()
    except OSError:
        return ""


def _usb_device(node: Path) -> Path | None:
    """The USB device folder above a video node's interface (the one holding idVendor), if there is one."""
    try:
        folder = (node / "device").resolve()
    except OSError:
        return None
    for candidate in (folder, *folder.parents):
        if (candidate / "idVendor").is_file():
            return candidate
        if candidate.name in ("devices", "sys", "") or candidate == candidate.parent:
            break
    return None


def _by_id(dev_root: Path) -> dict[str, str]:
    """videoN → its stable /dev/v4l/by-id/ name (a link that survives replugging, unlike the number)."""
    links: dict[str, str] = {}
    folder = dev_root / "v4l" / "by-id"
    if folder.is_dir():
        for link in sorted(folder.iterdir()):
            if link.is_symlink():
                links.setdefault(Path(os.path.normpath(folder / os.readlink(link))).name, str(link))
    return links


def find_v4l2(sysfs: Path = V4L2_SYSFS, dev_root: Path = DEV) -> list[Found]:
    """The V4L2 video nodes sysfs lists, in node order."""
    if not sysfs.is_dir():
        return []
    stable = _by_id(dev_root)
    nodes = sorted((p for p in sysfs.iterdir() if p.name.startswith("video")),
                   key=lambda p: int(p.name[5:]) if p.name[5:].isdigit() else 1 << 30)
    found = []
    for node in nodes:
        index = _read(node / "index")
        usb = _usb_device(node)
        parts = [f"node index {index or '?'}" + (" (frames)" if index == "0" else " (metadata or a second stream)")]
        if usb is not None:
            ids = f"USB {_read(usb / 'idVendor')}:{_read(usb / 'idProduct')}"
            product = " ".join(v for v in (_read(usb / "manufacturer"), _read(usb / "product")) if v)
            serial = _read(usb / "serial")
            parts.append(" ".join(v for v in (ids, product, f"serial {serial}" if serial else "") if v))
        path = stable.get(node.name, str(dev_root / node.name))
        if stable.get(node.name):
            parts.append(f"also {dev_root / node.name}")
        hint = f"tactile: {{driver: opencv, source: {path}}}" if index in ("0", "") else ""
        found.append(Found("camera (V4L2)", path, _read(node / "name") or node.name, "; ".join(parts), hint))
    return found


def find_serial_ports() -> list[Found]:
    from serial.tools import list_ports  # pyserial, a dependency (pymodbus' serial transport)

    found = []
    for port in sorted(list_ports.comports(), key=lambda p: p.device):
        ids = f"USB {port.vid:04x}:{port.pid:04x}" if port.vid is not None and port.pid is not None else ""
        details = "; ".join(v for v in (port.description if port.description not in ("n/a", None) else "", ids,
                                        f"serial {port.serial_number}" if port.serial_number else "") if v)
        name = port.product or (port.description if port.description not in ("n/a", None) else "") or "serial port"
        found.append(Found("serial port", port.device, name, details,
                           f"gripper: {{driver: robotiq, transport: rtu, serial: {port.device}}}"))
    return found


def _binding(module: str) -> object | None:
    try:
        return importlib.import_module(module)
    except (ImportError, OSError):
        return None


def find_realsense() -> Search:
    rs = _binding("pyrealsense2")
    if rs is None:
        return Search("RealSense", [], "pyrealsense2 is not installed (pip install 'clothcli[realsense]')")
    found = []
    for device in rs.context().query_devices():
        serial = device.get_info(rs.camera_info.serial_number)
        found.append(Found("RealSense", serial, device.get_info(rs.camera_info.name),
                           f"firmware {device.get_info(rs.camera_info.firmware_version)}",
                           f"depth: {{driver: realsense, serial: \"{serial}\"}}"))
    return Search("RealSense", found)


def find_kinect2() -> Search:
    lib = _binding("pylibfreenect2")
    if lib is None:
        return Search("Kinect v2", [], "pylibfreenect2 is not installed (pip install 'clothcli[kinect2]', "
                                       "on libfreenect2)")
    freenect = lib.Freenect2()
    found = []
    for i in range(freenect.enumerateDevices()):
        serial = freenect.getDeviceSerialNumber(i)
        serial = serial.decode() if isinstance(serial, bytes) else str(serial)
        found.append(Found("Kinect v2", serial, "Microsoft Kinect v2", "",
                           f"depth: {{driver: kinect2, serial: \"{serial}\"}}"))
    return Search("Kinect v2", found)


def find_all(sysfs: Path = V4L2_SYSFS, dev_root: Path = DEV) -> list[Search]:
    return [Search("V4L2 cameras", find_v4l2(sysfs, dev_root)), find_realsense(), find_kinect2(),
            Search("serial ports", find_serial_ports())]

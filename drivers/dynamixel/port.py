"""Opening a Dynamixel port the way the field learned to: by-id paths, latency, rebinding.

The port itself is dynamixel-sdk's ``PortHandler``; this module chooses the
path (``/dev/serial/by-id`` by serial number, which survives a re-plug where
``ttyUSBn`` does not), lowers the SDK's hard-coded 16 ms latency constant and
checks the FTDI ``latency_timer``.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

from puppet import mockhub
from puppet.errors import DeviceNotFound, DriverError

log = logging.getLogger("puppet.dynamixel")

BY_ID = Path("/dev/serial/by-id")
SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")


def resolve_port(port: str, serial: str = "", by_id_dir: Path = BY_ID) -> str:
    """The path to open: ``mock:NAME`` resolved, or the by-id entry holding ``serial``."""
    if serial:
        try:
            names = sorted(os.listdir(by_id_dir))
        except OSError:
            names = []
        hits = [n for n in names if serial in n]
        if not hits:
            raise DeviceNotFound(f"no adapter with serial {serial!r} in {by_id_dir}")
        return str(by_id_dir / hits[0])
    path = mockhub.resolve(port)
    if not isinstance(path, str) or not path:
        raise DriverError(f"port {port!r} resolved to {path!r}, not a path")
    if Path(path).name.startswith(("ttyUSB", "ttyACM")):
        log.warning(
            "%s: open Dynamixel adapters by /dev/serial/by-id/… or serial = …; "
            "ttyUSB numbers change on re-plug",
            path,
        )
    return path


def latency_timer_ms(path: str, sysfs: Path = SYSFS_USB_SERIAL) -> int | None:
    """The FTDI latency timer of the adapter behind ``path`` (None when not an FTDI/usb-serial)."""
    node = Path(os.path.realpath(path)).name
    try:
        return int((sysfs / node / "latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


def warn_latency(path: str, sysfs: Path = SYSFS_USB_SERIAL) -> bool:
    """Warn when the adapter's latency timer is not 1 ms; True when it warned."""
    value = latency_timer_ms(path, sysfs)
    if value is not None and value != 1:
        node = Path(os.path.realpath(path)).name
        log.warning(
            "%s: latency_timer is %d ms (want 1): reads will be slow; echo 1 | sudo tee %s",
            path,
            value,
            sysfs / node / "latency_timer",
        )
        return True
    return False


def open_port_handler(path: str, baud: int, latency_ms: float) -> Any:
    """A fresh, open ``PortHandler`` (never reuse one after a serial exception)."""
    try:
        import dynamixel_sdk
        import dynamixel_sdk.port_handler as port_handler
    except ImportError as exc:  # pragma: no cover - dependency is in pyproject
        raise DriverError(f"dynamixel-sdk is not installed: {exc}") from exc
    # The SDK's packet timeout is bytes·tx_time + 2·LATENCY_TIMER + 2 ms with
    # LATENCY_TIMER = 16 hard-coded: a silent servo would cost ~34 ms.
    port_handler.LATENCY_TIMER = latency_ms
    if not os.path.exists(path):
        raise DeviceNotFound(f"{path}: no such port")
    handler = dynamixel_sdk.PortHandler(path)
    try:
        handler.baudrate = baud
        if not handler.openPort():
            raise DriverError(f"{path}: baud {baud} is not supported by dynamixel-sdk")
    except (OSError, ValueError) as exc:
        raise DeviceNotFound(f"{path}: {exc}") from exc
    except Exception as exc:  # serial.SerialException is an IOError subclass, but be safe
        raise DriverError(f"{path}: {exc}") from exc
    return handler

"""Finding and opening the port: by-id links, globs, pyserial URLs, mocks."""

from __future__ import annotations

import glob
import os
from typing import Any

from puppet import mockhub
from puppet.errors import DeviceNotFound, DriverError

BY_ID = "/dev/serial/by-id"


def resolve(port: str) -> str:
    """The path to open now. By-id links and globs are re-resolved on every
    (re)open, so a board that re-enumerates as another ttyUSB is found again."""
    port = str(mockhub.resolve(port))
    if "://" in port:
        return port  # pyserial URL: loop://, socket://, rfc2217://
    if any(c in port for c in "*?["):
        matches = sorted(glob.glob(port))
        if not matches:
            raise DeviceNotFound(f"no serial port matches {port!r}")
        port = matches[0]
    if not os.path.exists(port):
        hint = ""
        if os.path.isdir(BY_ID):
            hint = f" (present: {', '.join(sorted(os.listdir(BY_ID))) or 'none'})"
        raise DeviceNotFound(f"serial port {port} is not present{hint}")
    return port


def open_port(path: str, baudrate: int, timeout: float, dtr: bool | None) -> Any:
    import serial

    try:
        ser = serial.serial_for_url(path, baudrate=baudrate, timeout=timeout, do_not_open=True)
        if dtr is not None:
            ser.dtr = dtr
        ser.open()
    except (serial.SerialException, OSError, ValueError) as exc:
        raise DriverError(f"cannot open {path}: {exc}") from exc
    return ser


def detect() -> list[str]:
    """Serial boards present, by their stable by-id names."""
    if os.path.isdir(BY_ID):
        return [os.path.join(BY_ID, n) for n in sorted(os.listdir(BY_ID))]
    return sorted(glob.glob("/dev/ttyUSB*") + glob.glob("/dev/ttyACM*"))

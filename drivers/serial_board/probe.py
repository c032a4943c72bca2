"""Recognising a sensor board by listening: the probe of ``puppet devices``.

A board streams on its own, so the probe only opens the port and reads: it
never writes. What it hears is matched against the line formats the driver
speaks (``csv``, ``keyvalue``) or the sync bytes of a binary frame; the result
is the ``[devices.options]`` that read it. A port that stays silent is left
for the families that ask (the Dynamixel ping); one that talks in a format
nobody knows is reported and claimed, so nothing writes to it.
"""

from __future__ import annotations

import errno
import itertools
import math
import re
import time
from typing import Any

from puppet.driver import Found

BAUDS = (115200, 9600, 57600, 250000)  # Arduino sketches' usual Serial.begin() rates
MIN_LINES = 3  # consistent lines before a format counts as recognised
_KV = re.compile(rb"([A-Za-z_][A-Za-z0-9_]*)\s*[=:]\s*([-+0-9.eE]+)")


def _number(text: bytes) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _header(lines: list[bytes], width: int) -> list[str] | None:
    """The last line of ``width`` distinct identifiers (``t,pot0,pot1``), if any."""
    for ln in reversed(lines):
        cells = [c.strip().decode(errors="replace") for c in ln.split(b",")]
        if (
            len(cells) == width
            and len(set(cells)) == width
            and all(_NAME.fullmatch(c) for c in cells)
        ):
            return cells
    return None


def recognise(data: bytes) -> dict[str, Any] | None:
    """The format of a byte stream: ``{"protocol": …, "fields": […], "lines": n}`` or None.

    The first line is dropped (the probe may have started mid-line); a format
    needs :data:`MIN_LINES` lines that agree (same columns or the same keys).
    """
    lines = [ln.strip() for ln in re.split(rb"[\r\n]+", data)[1:-1]]
    lines = [ln for ln in lines if ln]
    csv_rows: list[list[float]] = []
    kv_keys: list[tuple[str, ...]] = []
    for ln in lines:
        cells = [_number(c) for c in ln.split(b",")]
        if cells and all(c is not None for c in cells):
            csv_rows.append([c for c in cells if c is not None])
            continue
        pairs = _KV.findall(ln)
        if pairs and not _KV.sub(b"", ln).strip(b" ,;\t"):
            kv_keys.append(tuple(k.decode() for k, _ in pairs))
    if len(csv_rows) >= MIN_LINES:
        width = max(set(len(r) for r in csv_rows), key=[len(r) for r in csv_rows].count)
        rows = [r for r in csv_rows if len(r) == width]
        if len(rows) >= MIN_LINES:
            first = [r[0] for r in rows]
            clock = width > 1 and all(b > a for a, b in itertools.pairwise(first))
            names = (["t"] if clock else []) + [f"p{i}" for i in range(width - clock)]
            header = _header(lines, width)
            if header is not None:  # the sketch printed its column names: use them
                names = header
            lo = [min(r[k] for r in rows) for k in range(width)]
            hi = [max(r[k] for r in rows) for k in range(width)]
            return {
                "protocol": "csv", "fields": names, "lines": len(rows), "min": lo, "max": hi,
                "clock": names[0] if clock else "",
            }  # fmt: skip
    if len(kv_keys) >= MIN_LINES:
        keys = max(set(kv_keys), key=kv_keys.count)
        if kv_keys.count(keys) >= MIN_LINES:
            return {"protocol": "keyvalue", "fields": list(keys), "lines": kv_keys.count(keys)}
    if data.count(b"\xaa\x55") >= MIN_LINES:
        return {"protocol": "binary", "fields": [], "lines": data.count(b"\xaa\x55")}
    return None


def listen(port: str, baud: int, listen_s: float) -> bytes:
    """What the port sends within ``listen_s`` (stops early once a format is clear)."""
    import serial

    # exclusive: a port another probe (or a running puppet) holds is left alone
    ser = serial.serial_for_url(port, baudrate=baud, timeout=0.05, exclusive=True)
    try:
        data = bytearray()
        end = time.monotonic() + listen_s
        while time.monotonic() < end and len(data) < 16384:
            data += ser.read(4096)
            if data.count(b"\n") > 2 * MIN_LINES + 2 and recognise(bytes(data)) is not None:
                break
        return bytes(data)
    finally:
        ser.close()


def probe(port: str, listen_s: float, info: dict[str, object]) -> Found | None:
    """A board on ``port`` (listening only), a talker in an unknown format, or None (silent)."""
    heard = b""
    for baud in BAUDS:
        try:
            data = listen(port, baud, listen_s if baud == BAUDS[0] else min(listen_s, 0.3))
        except Exception as exc:  # a port we may not open or that vanished: not a board
            if getattr(exc, "errno", None) == errno.EACCES or "ermission denied" in str(exc):
                return Found(
                    "serial", str(info.get("product") or "serial port"), port, ok=False,
                    hints=[f"no permission to open {port}: `sudo usermod -aG dialout $USER`, "
                           "then log out and in again"],
                )  # fmt: skip
            return None
        if not data:
            return None  # silent: maybe a bus that answers questions (Dynamixel)
        heard = heard or data
        fmt = recognise(data)
        if fmt is None:
            continue
        options: dict[str, object] = {"port": port, "baudrate": baud, "protocol": fmt["protocol"]}
        if fmt["fields"]:
            options["fields"] = fmt["fields"]
        if fmt["protocol"] == "csv" and fmt.get("clock") != "t":
            options["time_field"] = fmt.get("clock", "")  # "": no board clock column
        hints = []
        if fmt["protocol"] == "binary":
            hints.append(
                "binary frames (sync AA 55): describe the fields in [devices.options.binary]"
            )
        return Found(
            "serial",
            str(info.get("product") or "sensor board"),
            port,
            options=options,
            details={"baud": baud, **fmt, **{k: v for k, v in info.items() if k != "port"}},
            hints=hints,
            ok=fmt["protocol"] != "binary",  # usable once its fields are described
        )
    return Found(
        "serial",
        str(info.get("product") or "serial device"),
        port,
        details={"heard_bytes": len(heard), **{k: v for k, v in info.items() if k != "port"}},
        hints=["it sends data, but in no line format puppet knows (csv, key=value, binary)"],
        ok=False,
    )

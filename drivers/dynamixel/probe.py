"""Finding a Dynamixel bus: a broadcast ping at each common baud rate.

PING is the one instruction every Protocol 2.0 servo answers without changing
anything: no register is written, torque stays as it is. It is also all the
probe sends, and only to a port that stayed silent while it listened first:
servos speak only when asked, so a port that talks on its own is something
else (a sensor board) and gets nothing written to it.
"""

from __future__ import annotations

import time
from typing import Any

from puppet.driver import Found
from puppet.drivers.dynamixel import protocol as p
from puppet.drivers.dynamixel.models import BY_NUMBER

BAUDS = (57600, 1_000_000, 2_000_000, 3_000_000, 4_000_000)  # factory default first
LISTEN_S = 0.03  # silence wanted before the ping
FIRST_REPLY_S = 0.05  # servos answer within their return delay (≤ 0.5 ms) plus USB latency
QUIET_S = 0.02  # a pause this long after a reply ends the scan
MAX_S = 0.5


# Model numbers a PING reports (ROBOTIS e-Manual), for naming what was found; the
# driver reads the control tables of drivers/dynamixel/models.py only.
MODEL_NAMES: dict[int, str] = {
    30: "MX-28(2.0)", 311: "MX-64(2.0)", 321: "MX-106(2.0)", 350: "XL-320",
    1000: "XH430-W210", 1010: "XH430-W350", 1020: "XM430-W350", 1030: "XM430-W210",
    1060: "XL430-W250", 1070: "XC430-W150", 1080: "XC430-W240", 1090: "2XL430-W250",
    1100: "XH540-W270", 1110: "XH540-W150", 1120: "XM540-W270", 1130: "XM540-W150",
    1190: "XL330-M077", 1200: "XL330-M288",
}  # fmt: skip


def model_name(number: int) -> str:
    m = BY_NUMBER.get(number)
    return m.name if m is not None else MODEL_NAMES.get(number, f"model {number}")


def parse_pings(data: bytes) -> dict[int, tuple[int, int]]:
    """``{id: (model number, firmware)}`` of the ping status packets in ``data``."""
    found: dict[int, tuple[int, int]] = {}
    start = 0
    while True:
        try:
            pkt, end = p.parse_one(data, start)
        except p.PacketError as exc:
            start = exc.args[1]
            continue
        if pkt is None:
            return found
        start = end
        if pkt.instruction == p.STATUS and len(pkt.params) >= 4:
            found[pkt.id] = (pkt.params[1] | (pkt.params[2] << 8), pkt.params[3])


def ping_scan(ser: Any) -> tuple[str, dict[int, tuple[int, int]]]:
    """("talks", {}) when the port sends unasked; else ("ok", servos that answered)."""
    ser.reset_input_buffer()
    ser.timeout = LISTEN_S
    if ser.read(64):
        return "talks", {}
    ser.write(p.packet(p.BROADCAST_ID, p.PING))
    ser.flush()
    data = bytearray()
    start = time.monotonic()
    last = start
    ser.timeout = 0.005
    while True:
        chunk = ser.read(1024)
        now = time.monotonic()
        if chunk:
            data += chunk
            last = now
        elif (data and now - last >= QUIET_S) or (not data and now - start >= FIRST_REPLY_S):
            break
        if now - start >= MAX_S:
            break
    return "ok", parse_pings(bytes(data))


def probe(port: str, info: dict[str, object], bauds: tuple[int, ...] = BAUDS) -> Found | None:
    import serial

    buses: dict[int, dict[int, tuple[int, int]]] = {}
    for baud in bauds:
        try:
            ser = serial.serial_for_url(port, baudrate=baud, timeout=LISTEN_S, exclusive=True)
        except (serial.SerialException, OSError, ValueError):
            continue  # a baud the adapter cannot do, or the port is busy/gone
        try:
            state, servos = ping_scan(ser)
        except (serial.SerialException, OSError):
            return None
        finally:
            ser.close()
        if state == "talks":
            return None  # not a Dynamixel bus: never write to it again
        if servos:
            buses[baud] = servos
    if not buses:
        return None
    baud, servos = max(buses.items(), key=lambda kv: len(kv[1]))
    ids = sorted(servos)
    models = sorted({model_name(m) for m, _ in servos.values()})
    hints = []
    if len(buses) > 1:
        hints.append(
            "servos answer at several baud rates: "
            + "; ".join(f"{b}: IDs {sorted(s)}" for b, s in sorted(buses.items()))
            + " (one bus needs one rate: set Baud Rate with Dynamixel Wizard)"
        )
    unknown = sorted({model_name(m) for m, _ in servos.values() if m not in BY_NUMBER})
    if unknown:
        hints.append(
            f"the driver has no control table for {', '.join(unknown)} (it knows "
            + ", ".join(sorted(m.name for m in BY_NUMBER.values()))
            + "): positions may read wrong"
        )
    if port.startswith("/dev/tty"):
        hints.append("no /dev/serial/by-id link: the ttyUSB number may change on re-plug")
    return Found(
        "dynamixel",
        f"{len(ids)} × {', '.join(models)}",
        port,
        options={"port": port, "baud": baud, "ids": _ids_spec(ids)},
        details={
            "baud": baud,
            "ids": ids,
            "models": {str(i): model_name(servos[i][0]) for i in ids},
            "firmware": {str(i): servos[i][1] for i in ids},
            "all_bauds": {str(b): sorted(s) for b, s in sorted(buses.items())},
            **{k: v for k, v in info.items() if k != "port"},
        },
        hints=hints,
    )


def _ids_spec(ids: list[int]) -> str:
    """``[1, 2, 3, 7]`` → ``"1-3,7"`` (the driver's ``ids`` syntax)."""
    parts: list[str] = []
    run: list[int] = []
    for i in ids:
        if run and i == run[-1] + 1:
            run.append(i)
            continue
        if run:
            parts.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
        run = [i]
    if run:
        parts.append(f"{run[0]}-{run[-1]}" if len(run) > 1 else str(run[0]))
    return ",".join(parts)

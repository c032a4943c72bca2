"""The emulated bus behind a pty, with a stable ``/dev/serial/by-id``-style link.

``DynamixelBusMock(name, options).start()`` returns the path of a symlink in a
by-id folder (``usb-ROBOTIS_Emulated_Bus_<serial>-if00-port0``) pointing at
the pty; the driver opens it with dynamixel-sdk's ``PortHandler`` like a real
adapter. ``vanish(downtime_s)`` closes the pty (the client gets EIO) and later
reappears under a new ``/dev/pts/N``, the link following, as a re-plugged USB
adapter does.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import pty
import select
import subprocess
import sys
import tempfile
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from puppet.config.schema import Where, opt
from puppet.drivers.dynamixel import protocol as p
from puppet.mocks.control import ControlFile
from puppet.mocks.dynamixel.bus import FAULT_KINDS, Bus, Fault
from puppet.mocks.dynamixel.models import MODELS
from puppet.mocks.dynamixel.servo import Servo
from puppet.threads import name_this_thread


def parse_ids(spec: str | list[int] | tuple[int, ...]) -> list[int]:
    """``"1-6,9"`` or a list → sorted unique IDs in 0..252."""
    if not isinstance(spec, str):
        ids = [int(i) for i in spec]
    else:
        ids = []
        for part in spec.replace(" ", "").split(","):
            if not part:
                continue
            if "-" in part:
                a, b = part.split("-", 1)
                lo, hi = int(a), int(b)
                if not 0 <= lo <= hi <= p.MAX_ID:  # before building the range: "1-1e18"
                    raise ValueError(f"IDs must be 0..{p.MAX_ID}, got {spec!r}")
                ids.extend(range(lo, hi + 1))
            else:
                ids.append(int(part))
    if not ids or any(not 0 <= i <= p.MAX_ID for i in ids):
        raise ValueError(f"IDs must be 0..{p.MAX_ID}, got {spec!r}")
    return sorted(set(ids))


@dataclass(frozen=True)
class FaultSpec:
    """A fault the emulator injects by itself (``faults = [{ kind = "silent", id = 3, after_s = 2 }]``)."""

    kind: str = opt(doc="drop, bad_crc, bad_length, alert or silent")
    id: int = opt(min=0, max=252, doc="the servo")
    after_s: float = opt(0.0, min=0.0, doc="seconds after the mock starts")
    for_s: float = opt(0.0, min=0.0, doc="how long it lasts (0 = until the mock stops)")
    count: int = opt(0, min=0, doc="replies it spoils (0 = every one while it lasts)")
    rate: float = opt(1.0, min=0.0, max=1.0, doc="chance that each reply is spoiled")
    value: int = opt(0x20, min=0, max=255, doc="alert: the Hardware Error Status (0x20 overload)")

    def check(self, where: Where) -> None:
        if self.kind not in FAULT_KINDS:
            raise where.key("kind").error("one of " + ", ".join(FAULT_KINDS), self.kind)


@dataclass(frozen=True)
class BusMockOptions:
    ids: str = opt("1-6", doc='servo IDs, e.g. "1-6,9"')
    baud: int = opt(4_000_000, min=9600, doc="bus baud rate")
    model: str = opt("XM430-W350", doc="servo model: XM430-W350 or XL-320")
    models: dict[str, str] = opt(default_factory=dict, doc="per-ID model override")  # noqa: RUF009
    return_delay_us: float = opt(0.0, min=0, max=508, doc="Return Delay Time of every servo")
    turnaround_us: float = opt(20.0, min=0, doc="servo turnaround added to every reply")
    motion: str = opt("sine", doc="waldo motion: sine, still, or a CSV path (time_s, deg per ID)")
    amplitude_deg: float = opt(30.0, doc="sine amplitude")
    period_s: float = opt(4.0, min=0.01, doc="sine period")
    serial: str = opt(
        "", doc="adapter serial number in the by-id name (default from the mock name)"
    )
    by_id_dir: str = opt("", doc="folder for the by-id link (default a temp folder)")
    spin_us: float = opt(
        0.0,
        min=0,
        doc="busy-wait the last µs before a reply, plus how late sleeps have been waking "
        "(precise; burns a core)",
    )
    process: bool = opt(
        False, doc="run the bus in a child process (its timing does not share our GIL)"
    )
    faults: tuple[FaultSpec, ...] = opt((), doc="faults injected on a schedule")
    check_baud: bool = opt(
        False,
        doc="answer only while the host's port is set to the bus baud, as real servos do "
        "(a baud scan then finds the right one)",
    )
    control: str = opt(
        "",
        doc='a JSON file that poses the servos by hand: {"1": deg, "2": {wave}, '
        '"unplugged": false} (see mocks/control.py); overrides motion',
    )

    def check(self, where: Where) -> None:
        try:
            ids = parse_ids(self.ids)
        except ValueError as exc:
            raise where.key("ids").error('IDs like "1-6,9" in 0..252', self.ids) from exc
        for k, fault in enumerate(self.faults):
            if fault.id not in ids:
                raise where.key("faults").index(k).key("id").error(f"one of ids {ids}", fault.id)
        for m in (self.model, *self.models.values()):
            if m not in MODELS:
                raise where.key("model").error("one of " + ", ".join(MODELS), m)


def sine_motion(
    index: int, ticks_per_rev: float, amplitude_deg: float, period_s: float
) -> Callable[[float], float]:
    center = ticks_per_rev / 2
    amp = amplitude_deg / 360.0 * ticks_per_rev
    phase = index * 0.7

    def motion(t: float) -> float:
        return center + amp * math.sin(2 * math.pi * t / period_s + phase)

    return motion


def replay_motion(path: Path, column: int, ticks_per_rev: float) -> Callable[[float], float]:
    """Linear interpolation of one column (degrees) of a CSV of ``time_s, deg, deg…``; loops."""
    rows = []
    for line in path.read_text().splitlines():
        parts = [x.strip() for x in line.split(",")]
        try:
            rows.append([float(x) for x in parts])
        except ValueError:
            continue  # header
    times = [r[0] for r in rows]
    values = [r[1 + column % (len(r) - 1)] for r in rows]
    span = times[-1] - times[0] if len(times) > 1 else 1.0
    center = ticks_per_rev / 2

    def motion(t: float) -> float:
        tt = times[0] + (t % span)
        import bisect

        k = max(1, min(len(times) - 1, bisect.bisect_right(times, tt)))
        t0, t1 = times[k - 1], times[k]
        w = 0.0 if t1 == t0 else (tt - t0) / (t1 - t0)
        deg = values[k - 1] + w * (values[k] - values[k - 1])
        return center + deg / 360.0 * ticks_per_rev

    return motion


def control_motion(
    control: ControlFile, dxl_id: int, ticks_per_rev: float
) -> Callable[[float], float]:
    """The servo where the control file puts it (degrees from the model's centre)."""
    center = ticks_per_rev / 2

    def motion(t: float) -> float:
        return center + control.value(str(dxl_id), 0.0) / 360.0 * ticks_per_rev

    return motion


class DynamixelBusMock:
    """A Protocol 2.0 bus of emulated servos on a pty (``[[mocks]] kind = "dynamixel"``)."""

    Options = BusMockOptions

    def __init__(self, name: str = "dxl", options: BusMockOptions | None = None) -> None:
        self.name = name
        self.options = options or BusMockOptions()
        o = self.options
        self.bus = Bus(o.baud, o.turnaround_us * 1e-6)
        self.t0 = time.perf_counter()
        self.control = ControlFile(o.control) if o.control else None
        self._pulled = False  # unplugged by the control file
        for k, dxl_id in enumerate(parse_ids(o.ids)):
            model = MODELS[o.models.get(str(dxl_id), o.model)]
            servo = self.bus.add(dxl_id, model, return_delay_us=o.return_delay_us)
            if self.control is not None:
                servo.motion = control_motion(self.control, dxl_id, model.ticks_per_rev)
            elif o.motion == "sine":
                servo.motion = sine_motion(k, model.ticks_per_rev, o.amplitude_deg, o.period_s)
            elif o.motion not in ("still", ""):
                servo.motion = replay_motion(Path(o.motion), k, model.ticks_per_rev)
            servo.update(0.0)
        serial = o.serial or "".join(ch for ch in name.upper() if ch.isalnum())[:12] or "DXL"
        self.serial = serial
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if o.by_id_dir:
            self.by_id_dir = Path(o.by_id_dir)
            self.by_id_dir.mkdir(parents=True, exist_ok=True)
        else:
            self._tmp = tempfile.TemporaryDirectory(prefix="dxl-by-id-")
            self.by_id_dir = Path(self._tmp.name)
        self.link = self.by_id_dir / f"usb-ROBOTIS_Emulated_Bus_{serial}-if00-port0"
        self._lock = threading.RLock()  # guards the bus model (tests poke servos)
        self._master = -1
        self._slave = -1
        self._old_slave = -1
        self.pty_path = ""
        self._stop = threading.Event()
        self._gone_until = 0.0
        self._thread: threading.Thread | None = None
        self._wake_r, self._wake_w = os.pipe()
        self._switch = sys.getswitchinterval()
        self._child: subprocess.Popen[str] | None = None
        # (bus time, fault, start?) in time order: applied by the bus loop
        self._schedule: list[tuple[float, FaultSpec, bool]] = sorted(
            [(f.after_s, f, True) for f in o.faults]
            + [(f.after_s + f.for_s, f, False) for f in o.faults if f.for_s > 0],
            key=lambda e: (e[0], not e[2]),
        )

    # -- lifecycle ------------------------------------------------------------------------
    def start(self) -> str:
        if self.options.process:
            return self._start_child()
        # dynamixel-sdk busy-waits holding the GIL; in-process the bus thread would
        # only run every 5 ms (the default switch interval) and replies would time out.
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, 100e-6))
        self.t0 = time.perf_counter()
        self._open_pty()
        self._thread = threading.Thread(target=self._run, name=f"mock:{self.name}", daemon=True)
        self._thread.start()
        return str(self.link)

    def stop(self) -> None:
        if self._child is not None:
            self._stop_child()
        else:
            self._stop.set()
            os.write(self._wake_w, b"x")
            if self._thread is not None:
                self._thread.join(timeout=5)
            self._close_pty()
            sys.setswitchinterval(self._switch)
        with contextlib.suppress(OSError):
            os.close(self._wake_r)
            os.close(self._wake_w)
        if self._tmp is not None:
            self._tmp.cleanup()

    # -- in a child process -------------------------------------------------------------
    def _start_child(self) -> str:
        """``puppet mock dynamixel`` with these options in a child; its by-id link is ours."""
        opts = dataclasses.replace(self.options, process=False)
        if not opts.by_id_dir:
            opts = dataclasses.replace(opts, by_id_dir=str(self.by_id_dir))
        if not opts.serial:
            opts = dataclasses.replace(opts, serial=self.serial)
        root = Path(__file__).resolve().parents[2]
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), env.get("PYTHONPATH")) if p)
        cmd = [sys.executable, "-m", "puppet.mocks.dynamixel.cli", "--options-json"]
        cmd += [json.dumps(dataclasses.asdict(opts)), "--exit-on-stdin-eof"]
        # stdin stays open while we live: the child exits when it reads EOF (we died)
        self._child = subprocess.Popen(
            cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env
        )
        assert self._child.stdout is not None
        path = self._child.stdout.readline().strip()
        if not path:
            self._stop_child()
            raise RuntimeError(f"mock {self.name}: the emulator process did not start")
        self.link = Path(path)
        return path

    def _stop_child(self) -> None:
        child, self._child = self._child, None
        if child is None:
            return
        child.terminate()
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait(5)
        for stream in (child.stdin, child.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()

    def _in_process(self, what: str) -> None:
        if self.options.process:
            raise RuntimeError(f"mock {self.name}: {what} needs process = false")

    def now(self) -> float:
        return time.perf_counter() - self.t0

    def servo(self, dxl_id: int) -> Servo:
        self._in_process("servo()")
        return self.bus.servos[dxl_id]

    def inject(
        self, kind: str, dxl_id: int, count: int | None = 1, rate: float = 1.0, value: int = 0x20
    ) -> None:
        self._in_process("inject()")
        with self._lock:
            self.bus.inject(Fault(kind, dxl_id, count, rate, value))

    def clear(self, dxl_id: int | None = None) -> None:
        self._in_process("clear()")
        with self._lock:
            self.bus.clear(dxl_id)

    def pending_faults(self, dxl_id: int | None = None) -> int:
        """Injected faults not yet used up (on ``dxl_id``, or on any servo)."""
        with self._lock:
            return sum(1 for f in self.bus.faults if dxl_id is None or f.id == dxl_id)

    def vanish(self, downtime_s: float) -> None:
        """Unplug: the pty closes now and a new one appears after ``downtime_s``."""
        self._in_process("vanish()")
        with self._lock:
            self._gone_until = time.perf_counter() + downtime_s
            # hold the old slave open while away so the new pty cannot reuse its number
            self._old_slave = self._slave
            self._slave = -1
            self._close_pty()
        os.write(self._wake_w, b"x")

    # -- pty --------------------------------------------------------------------------------
    def _open_pty(self) -> None:
        master, slave = pty.openpty()
        tty.setraw(master)
        tty.setraw(slave)  # keep the slave open: else the master reads EIO when a client closes
        self._master, self._slave = master, slave
        self.pty_path = os.ttyname(slave)
        tmp = self.link.with_suffix(".tmp")
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(self.pty_path)
        tmp.replace(self.link)

    def _close_pty(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.link.unlink()
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1

    # -- the bus loop -------------------------------------------------------------------------
    def _run(self) -> None:
        name_this_thread()
        buf = bytearray()
        bus_free = 0.0  # when the last reply finished on the wire
        arrived = 0.0
        wait = _Waiter(self.options.spin_us * 1e-6)
        while not self._stop.is_set():
            if self._schedule and self.now() >= self._schedule[0][0]:
                self._apply_schedule()
            if self.control is not None:
                self._follow_plug()
            master = self._master
            if master < 0:
                if self._gone_until and time.perf_counter() >= self._gone_until:
                    with self._lock:
                        self._gone_until = 0.0
                        self._open_pty()
                        if self._old_slave >= 0:
                            with contextlib.suppress(OSError):
                                os.close(self._old_slave)
                            self._old_slave = -1
                    buf.clear()
                    continue
                select.select([self._wake_r], [], [], 0.01)
                self._drain_wake()
                continue
            try:
                idle = 0.05
                if self._schedule:
                    idle = max(0.0, min(idle, self._schedule[0][0] - self.now()))
                ready, _, _ = select.select([master, self._wake_r], [], [], idle)
            except (OSError, ValueError):
                continue
            if self._wake_r in ready:
                self._drain_wake()
            if master not in ready:
                continue
            try:
                chunk = os.read(master, 4096)
            except OSError:
                continue
            now = time.perf_counter()
            if not buf:
                arrived = now
            buf += chunk
            start = 0
            while True:
                try:
                    pkt, end = p.parse_one(buf, start)
                except p.PacketError as exc:
                    self.bus.counts["bad_packets"] += 1
                    start = exc.args[1]
                    continue
                if pkt is None:
                    del buf[:end]
                    break
                n = end - buf.find(p.HEADER, start)
                start = end
                if not self._baud_matches(master):
                    self.bus.counts["bad_packets"] += 1  # at another baud it is line noise
                    continue
                # the instruction's last byte is on the wire after its own wire time
                t_in = max(arrived, bus_free) + self.bus.wire(n)
                with self._lock:
                    replies = self.bus.handle(t_in - self.t0, pkt)
                for r in replies:
                    due = t_in + r.at
                    wait.until(due)
                    try:
                        os.write(master, r.data)
                    except OSError:
                        break
                bus_free = t_in + (replies[-1].at if replies else 0.0)
                arrived = bus_free

    def _baud_matches(self, master: int) -> bool:
        if not self.options.check_baud:
            return True
        import termios

        want = getattr(termios, f"B{self.options.baud}", None)
        try:
            speed = termios.tcgetattr(master)[5]  # the pty's pair shares the host's settings
        except (OSError, termios.error):
            return True
        return want is None or speed == want

    def _follow_plug(self) -> None:
        """Unplug and plug back in as the control file says."""
        assert self.control is not None
        pulled = self.control.unplugged
        if pulled and not self._pulled:
            self.vanish(1e9)
        elif self._pulled and not pulled:
            with self._lock:
                self._gone_until = time.perf_counter()
        self._pulled = pulled

    def _apply_schedule(self) -> None:
        now = self.now()
        with self._lock:
            while self._schedule and now >= self._schedule[0][0]:
                _, f, begin = self._schedule.pop(0)
                if begin:
                    count = f.count or None
                    self.bus.inject(Fault(f.kind, f.id, count, f.rate, f.value))
                else:
                    self.bus.clear(f.id)

    def _drain_wake(self) -> None:
        with contextlib.suppress(BlockingIOError, OSError):
            os.set_blocking(self._wake_r, False)
            os.read(self._wake_r, 64)


class _Waiter:
    """Sleep, then busy-wait the last stretch before a reply is due.

    With ``spin`` > 0 the stretch is ``spin`` plus how late recent sleeps woke
    (their 90th percentile): on a busy machine a sleep can overshoot by more
    than a fixed margin, and the reply would then be late by that much. Without
    ``spin`` it only sleeps.
    """

    def __init__(self, spin: float, window: int = 64, cap: float = 2e-3) -> None:
        self.spin = spin
        self.cap = cap
        self.margin = spin
        self._late: deque[float] = deque(maxlen=window)
        self._count = 0

    def until(self, deadline: float) -> None:
        clock = time.perf_counter
        wake = deadline - self.margin
        delay = wake - clock()
        if delay > 0:
            time.sleep(delay)
            if self.spin > 0:
                self._learn(clock() - wake)
        if self.spin > 0:
            while clock() < deadline:
                pass

    def _learn(self, late: float) -> None:
        self._late.append(late)
        self._count += 1
        if self._count % 16 == 0:  # re-rank now and then: a sort per reply costs more
            ranked = sorted(self._late)
            p90 = ranked[int(0.9 * (len(ranked) - 1))]
            self.margin = self.spin + min(max(p90, 0.0), self.cap)

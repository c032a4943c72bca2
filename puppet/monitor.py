"""``puppet monitor``: every channel of every device, live (jstest/evtest for all families).

The daemon runs as for ``puppet run`` (mocks, pumps, the loop); this view only
reads its channel table and device statuses. A channel *moves* when it leaves
a band around where it last moved to (3 % of its range), so sensor noise does
not count; the highlight goes to the channel that last *started* moving after
a rest, so a counter or a sensor that never stops does not steal it from the
stick a person has just grabbed.

Keys: ``1``–``9`` (or Tab, in turn) show one device, ``0`` all of them, ``c`` copies the
highlighted channel's name (printed, and sent to the terminal's clipboard
with an OSC 52 escape), ``q`` quits.
"""

from __future__ import annotations

import base64
import math
import os
import select
import shutil
import signal
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from puppet.types import Health

MOVE_SHARE = 0.03  # of a channel's range: smaller changes are noise
REST_S = 0.3  # still this long, then moving again: the highlight goes to it
RATE_WINDOW_S = 0.5
KEYS_HELP = "1-9/Tab one device  0 all  c copy name  q quit"
_COLOURS = {Health.OK: "32", Health.STALE: "33", Health.OFFLINE: "90", Health.FAULT: "31"}


@dataclass
class Track:
    """What the view remembers of one channel."""

    ref: float = math.nan  # the value where it last moved to
    moved_at: float = -math.inf
    lo: float = math.inf  # seen so far: the bar's range when the spec gives none
    hi: float = -math.inf
    count_at: tuple[float, int] = (0.0, 0)  # (time, sample count) at the rate window's start
    rate_hz: float = 0.0


def bar(value: float, lo: float, hi: float, width: int = 24) -> str:
    """``value`` on a ``lo..hi`` scale; a centred range gets its middle marked."""
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return " " * width
    u = min(max((value - lo) / (hi - lo), 0.0), 1.0)
    pos = round(u * (width - 1))
    mid = round(0.5 * (width - 1)) if lo < 0 < hi else -1
    return "".join("█" if i == pos else ("┆" if i == mid else "·") for i in range(width))


def osc52(text: str) -> str:
    """The escape that puts ``text`` on the terminal's clipboard (xterm, kitty, tmux …)."""
    return f"\x1b]52;c;{base64.b64encode(text.encode()).decode()}\x07"


class Monitor:
    """The view's state and rendering; ``update`` and ``screen`` are pure of I/O (tested)."""

    def __init__(self, daemon: Any) -> None:
        self.daemon = daemon
        self.tracks: dict[str, Track] = {}
        self.last_moved = ""
        self.device_filter = ""  # "": every device
        self.message = ""  # the footer's last notice (what was copied)
        self.copied: list[str] = []  # printed again on exit, after the screen is gone

    # -- state ---------------------------------------------------------------

    def devices(self) -> list[str]:
        return [d.name for d in self.daemon.config.devices]

    def _range(self, cid: str, track: Track) -> tuple[float, float]:
        spec = self.daemon.channels.specs.get(cid)
        if (
            spec is not None
            and math.isfinite(spec.minimum)
            and math.isfinite(spec.maximum)
            and spec.maximum > spec.minimum
        ):
            return spec.minimum, spec.maximum
        return track.lo, track.hi

    def update(self, now: float) -> None:
        table = self.daemon.channels
        names = table.names()
        for i, cid in enumerate(names):
            if not math.isfinite(table.stamps[i]):
                continue  # declared (bound), no sample yet
            v = float(table.values[i])
            t = self.tracks.get(cid)
            if t is None:
                t = self.tracks[cid] = Track(ref=v, count_at=(now, int(table.counts[i])))
            if math.isfinite(v):
                t.lo, t.hi = min(t.lo, v), max(t.hi, v)
            lo, hi = self._range(cid, t)
            span = hi - lo if math.isfinite(hi - lo) and hi > lo else 0.0
            band = MOVE_SHARE * span if span > 0 else max(1e-3, 0.05 * abs(t.ref))
            if math.isfinite(v) and (not math.isfinite(t.ref) or abs(v - t.ref) > band):
                if math.isfinite(t.ref):
                    if now - t.moved_at > REST_S:  # it *started* moving: a hand on it
                        self.last_moved = cid
                    t.moved_at = now
                t.ref = v
            t0, c0 = t.count_at
            if now - t0 >= RATE_WINDOW_S:
                count = int(table.counts[i])
                t.rate_hz = (count - c0) / (now - t0)
                t.count_at = (now, count)

    def handle_key(self, key: str, out: TextIO | None = None) -> bool:
        """Act on one key; False when it asks to quit."""
        if key in ("q", "Q", "\x03"):
            return False
        devices = self.devices()
        if key == "\t" and devices:  # the next device, then all of them again
            at = devices.index(self.device_filter) + 1 if self.device_filter else 0
            key = str(at + 1) if at < len(devices) and at < 9 else "0"
        if key == "0":
            self.device_filter = ""
            self.message = "showing every device"
        elif key.isdigit() and 1 <= int(key) <= len(devices):
            self.device_filter = devices[int(key) - 1]
            self.message = f"showing {self.device_filter} only (0: all)"
        elif key == "c":
            if self.last_moved:
                self.message = f"copied: {self.last_moved}"
                self.copied.append(self.last_moved)
                if out is not None:
                    out.write(osc52(self.last_moved))
            else:
                self.message = "nothing moved yet: wiggle a control first"
        return True

    # -- rendering -----------------------------------------------------------

    def visible(self) -> list[str]:
        names = [n for n in self.daemon.channels.names() if n in self.tracks]
        if self.device_filter:
            names = [n for n in names if n.split("/", 1)[0] == self.device_filter]
        return names

    def screen(self, width: int = 100, height: int = 40, now: float | None = None) -> str:
        d = self.daemon
        now = d.clock.now() if now is None else now
        statuses = list(d.devices or [p.status() for p in d.pumps])
        shown = self.device_filter or "every device"
        rows = [f"\x1b[1mpuppet monitor\x1b[0m  {d.config.source.name} — {shown}", ""]
        for k, s in enumerate(statuses, 1):
            if self.device_filter and s.name != self.device_filter:
                continue
            c = _COLOURS[s.health]
            rows.append(
                f" {k} \x1b[{c}m{s.health.value:<8}\x1b[0m {s.name:<14} {s.driver:<10} "
                f"{s.rate_hz:7.0f} smp/s  errors {s.errors:<4} reconnects {s.reconnects:<3} "
                f"{s.detail[:40]}"
            )
        rows.append("")
        health = {s.name: s.health for s in statuses}
        names = self.visible()
        room = max(3, height - len(rows) - 4)
        name_w = min(36, max([12] + [len(n) for n in names]))
        table = d.channels
        index = {n: i for i, n in enumerate(table.names())}
        for cid in names[:room]:
            t = self.tracks[cid]
            i = index[cid]
            v = float(table.values[i])
            lo, hi = self._range(cid, t)
            fresh = now - table.stamps[i] <= table.stale_after[i]
            state = "" if fresh else " \x1b[33mstale\x1b[0m"
            if health.get(cid.split("/", 1)[0]) in (Health.OFFLINE, Health.FAULT):
                state = " \x1b[31mdevice down\x1b[0m"
            line = f"{cid:<{name_w}} {v:+11.4f}  {bar(v, lo, hi)}  {t.rate_hz:6.0f} Hz{state}"
            if cid == self.last_moved:
                rows.append(f"\x1b[7m▶ {line}\x1b[0m")
            elif now - t.moved_at < 0.5:
                rows.append(f"\x1b[1m• {line}\x1b[0m")
            else:
                rows.append(f"  {line}")
        if len(names) > room:
            rows.append(f"  … {len(names) - room} more channels (1-9: one device)")
        if not names:
            rows.append("  no samples yet" + (" from this device" if self.device_filter else ""))
        rows += [
            "",
            f"last moved: {self.last_moved or '—'}"
            + (f"   {self.message}" if self.message else ""),
            KEYS_HELP,
        ]
        return "\n".join(r[: width + 16] + "\x1b[K" for r in rows)

    def snapshot(self) -> str:
        """The screen without escapes (``--once``, a pipe)."""
        import re

        return re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", self.screen(width=200, height=10_000))


class _Keys:
    """cbreak mode on stdin while the view runs (nothing when stdin is not a terminal)."""

    def __init__(self) -> None:
        self.fd = -1
        self.saved: Any = None

    def __enter__(self) -> _Keys:
        try:
            import termios
            import tty

            fd = sys.stdin.fileno()
            if os.isatty(fd):
                self.saved = termios.tcgetattr(fd)
                tty.setcbreak(fd)
                self.fd = fd
        except (ImportError, OSError, ValueError):
            self.fd = -1
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fd >= 0 and self.saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)

    def read(self, timeout: float) -> str:
        if self.fd < 0:
            time.sleep(timeout)
            return ""
        if not select.select([self.fd], [], [], timeout)[0]:
            return ""
        return os.read(self.fd, 32).decode(errors="ignore")


def run_monitor(
    config: str | None,
    duration: float | None = None,
    once: bool = False,
    out: TextIO | None = None,
) -> int:
    from puppet.config import load
    from puppet.daemon import Daemon

    out = out or sys.stdout
    cfg = load(config)
    daemon = Daemon(cfg)
    view = Monitor(daemon)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    once = once or not out.isatty()  # a pipe gets one plain snapshot, not a screen
    interactive = not once
    end = math.inf if duration is None else time.monotonic() + duration
    if once and duration is None:
        end = time.monotonic() + 1.0
    daemon.start()
    try:
        with _Keys() as keys:
            if interactive:
                out.write("\x1b[?25l\x1b[2J")
            while not stop.is_set() and time.monotonic() < end:
                for key in keys.read(0.05):
                    if not view.handle_key(key, out):
                        stop.set()
                view.update(daemon.clock.now())
                if interactive:
                    size = shutil.get_terminal_size((100, 40))
                    out.write("\x1b[H" + view.screen(size.columns, size.lines) + "\x1b[J")
                    out.flush()
    except KeyboardInterrupt:
        pass
    finally:
        if interactive:
            out.write("\x1b[?25h\n" + "".join(f"copied: {c}\n" for c in view.copied))
        daemon.stop()
    if not interactive:
        view.update(daemon.clock.now())
        out.write(view.snapshot() + "\n")
    out.flush()
    return 0


__all__: Sequence[str] = ("Monitor", "bar", "osc52", "run_monitor")

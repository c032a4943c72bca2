"""``puppet show SHOW.toml``: a multi-station show from one terminal.

The show file names the stage's config and each station's::

    [show]
    stage = "stage.toml"

    [[show.stations]]
    name = "face"
    config = "face.toml"

Each station runs as a child process (``puppet run STATION.toml --headless
--status off``, its output prefixed with its name), the stage in front, with
its status display and viewer. A station that exits while the show runs is
reported with its exit code and last line, and started again after a
back-off (``restart``, at most ``max_restarts`` times; then it is reported as
given up, and the show goes on without it); one that exits with code 2 (a
bad config or option) is not restarted. Every config is checked before
anything starts. Ending the stage (``q``,
Ctrl-C, ``--duration``) ends the show: the stage stops first (its last take
command reaches the stations), then each station gets SIGINT and
``stop_timeout_s`` to finish its take, then SIGKILL.
"""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import io
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

from puppet.config.schema import Where, opt, parse
from puppet.errors import ConfigError


@dataclass(frozen=True)
class StationEntry:
    name: str
    config: Path
    restart: bool = True
    args: tuple[str, ...] = ()  # more `puppet run` options for this station


@dataclass(frozen=True)
class ShowSection:
    stage: Path
    stations: tuple[StationEntry, ...] = ()
    max_restarts: int = opt(5, min=0, max=1000, doc="restarts of one station before giving up")
    restart_delay_s: float = opt(1.0, min=0.0, max=60.0, doc="first back-off; doubles")
    stop_timeout_s: float = opt(10.0, min=0.1, max=120.0, doc="a station's time to finish")
    start_delay_s: float = opt(0.5, min=0.0, max=30.0, doc="stations first, then the stage")


def load_show(path: Path) -> ShowSection:
    """The ``[show]`` table; relative config paths are relative to the show file."""
    where = Where(str(path))
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise ConfigError(str(path), "", "a readable show file", exc.strerror or str(exc)) from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(str(path), "", "valid TOML", str(exc)) from None
    if set(data) != {"show"}:
        extra = sorted(set(data) - {"show"})
        raise where.key(extra[0] if extra else "show").error(
            "a show file with one [show] table", extra[0] if extra else "nothing"
        )
    base = path.resolve().parent
    table = dict(data["show"]) if isinstance(data["show"], dict) else data["show"]
    if isinstance(table, dict):
        if isinstance(table.get("stage"), str):
            table["stage"] = str(base / table["stage"])
        stations = table.get("stations")
        if isinstance(stations, list):
            table["stations"] = [
                {**s, "config": str(base / s["config"])}
                if isinstance(s, dict) and isinstance(s.get("config"), str)
                else s
                for s in stations
            ]
    show = parse(ShowSection, table, where.key("show"))
    if not show.stage.is_file():
        raise where.key("show").key("stage").error("an existing config file", str(show.stage))
    seen: set[str] = set()
    for i, st in enumerate(show.stations):
        w = where.key("show").key("stations").index(i)
        if st.name in seen:
            raise w.key("name").error("a station name used once", st.name)
        seen.add(st.name)
        if not st.config.is_file():
            raise w.key("config").error("an existing config file", str(st.config))
    return show


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the show process dies (even by SIGKILL)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class Child:
    """One station process: started, watched, restarted, stopped."""

    def __init__(self, entry: StationEntry, show: ShowSection, out: IO[str]) -> None:
        self.entry = entry
        self.show = show
        self.out = out
        self.proc: subprocess.Popen[str] | None = None
        self.restarts = 0
        self.gave_up = False
        self.tail: deque[str] = deque(maxlen=20)
        self.exits: list[int] = []
        self._next_start = 0.0
        self._delay = show.restart_delay_s

    def command(self) -> list[str]:
        return [
            sys.executable, "-m", "puppet", "run", str(self.entry.config),
            "--headless", "--status", "off", *self.entry.args,
        ]  # fmt: skip

    def start(self) -> None:
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        # Its own session: Ctrl-C in the terminal reaches the stage only, which
        # then stops the stations in order (a take must end after the stage's).
        self.proc = subprocess.Popen(
            self.command(),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=env,
            start_new_session=True,
            preexec_fn=_die_with_parent,
        )
        threading.Thread(target=self._pump, args=(self.proc,), daemon=True).start()
        self.say(f"started (pid {self.proc.pid})")

    def say(self, text: str) -> None:
        with contextlib.suppress(ValueError, OSError):
            print(f"[{self.entry.name}] {text}", file=self.out, flush=True)

    def _pump(self, proc: subprocess.Popen[str]) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            self.say(line)

    def poll(self, now: float) -> None:
        """Report a station that died; start it again when its back-off is over."""
        if self.gave_up:
            return
        if self.proc is not None:
            code = self.proc.poll()
            if code is None:
                return
            self.exits.append(code)
            last = next((line for line in reversed(self.tail) if line.strip()), "")
            self.proc = None
            why = f"exited with code {code}" + (f": {last}" if last else "")
            if code == 2:  # bad usage or config: starting it again cannot help
                self.gave_up = True
                self.say(f"{why}; not restarted (its config or options are wrong)")
                return
            if not self.entry.restart or self.restarts >= self.show.max_restarts:
                self.gave_up = True
                self.say(f"{why}; not restarted ({self.restarts} restarts): the show goes on")
                return
            self._next_start = now + self._delay
            self.say(f"{why}; restarting in {self._delay:g} s")
            self._delay = min(self._delay * 2, 30.0)
            return
        if now >= self._next_start:
            self.restarts += 1
            self.start()

    def stop(self) -> None:
        proc = self.proc
        if proc is None or proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGINT)
        try:
            proc.wait(self.show.stop_timeout_s)
        except subprocess.TimeoutExpired:
            self.say(f"did not stop within {self.show.stop_timeout_s:g} s: killed")
            with contextlib.suppress(ProcessLookupError):
                proc.kill()
            proc.wait(5)
        self.exits.append(proc.returncode)


class Supervisor:
    """The stations of a show: start them, watch them, stop them."""

    def __init__(self, show: ShowSection, out: IO[str] = sys.stderr) -> None:
        self.children = [Child(entry, show, out) for entry in show.stations]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="show", daemon=True)
        self._lock = threading.Lock()

    def start(self) -> None:
        for child in self.children:
            child.start()
        self._thread.start()

    def _watch(self) -> None:
        while not self._stop.wait(0.2):
            with self._lock:
                if self._stop.is_set():
                    return
                for child in self.children:
                    child.poll(time.monotonic())

    def stop(self) -> None:
        with self._lock:
            self._stop.set()
        self._thread.join(timeout=2)
        threads = [threading.Thread(target=c.stop) for c in self.children]
        for t in threads:
            t.start()
        for t in threads:
            t.join()

    def summary(self) -> list[dict[str, Any]]:
        return [
            {
                "name": c.entry.name,
                "restarts": c.restarts,
                "gave_up": c.gave_up,
                "exits": list(c.exits),
            }
            for c in self.children
        ]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "show",
        help="run a multi-station show: the stations as child processes, the stage in front",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  puppet show configs/stations/show.toml --duration 30 --record",
    )
    p.add_argument("show", type=Path, help="the show file ([show] stage, [[show.stations]])")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    p.add_argument(
        "--record",
        nargs="?",
        const="",
        metavar="DIR",
        help="the stage records from the start (into DIR, default its [record] dir); "
        "the stations record the same take",
    )
    p.add_argument("--headless", action="store_true", help="never open the stage's viewer")
    p.add_argument("--status", choices=["auto", "tty", "log", "off"], help="stage status display")
    p.add_argument("--json", action="store_true", help="print the stage's stats and the stations'")
    p.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    import json

    from puppet import cli
    from puppet.config import load

    show = load_show(args.show)
    stage_cfg = load(show.stage)  # a bad config fails before anything starts
    for entry in show.stations:
        load(entry.config)
    record = args.record
    if record == "":
        section = stage_cfg.sections.get("record")
        record = str(getattr(section, "dir", "takes"))
    supervisor = Supervisor(show, sys.stderr)
    supervisor.start()
    code = 1
    try:
        time.sleep(show.start_delay_s)
        stage_args = argparse.Namespace(
            config=str(show.stage),
            duration=args.duration,
            headless=args.headless,
            view=False,
            record=record,
            rate=None,
            status=args.status,
            json=args.json,
        )
        if args.json:  # one JSON object: the stage's summary and the stations'
            captured = io.StringIO()
            with contextlib.redirect_stdout(captured):
                code = cli.cmd_run(stage_args)
        else:
            code = cli.cmd_run(stage_args)
    finally:
        supervisor.stop()
    stations = supervisor.summary()
    for st in stations:
        if st["gave_up"]:
            print(f"show: station {st['name']} gave up after {st['restarts']} restarts",
                  file=sys.stderr)  # fmt: skip
    if args.json:
        text = captured.getvalue().strip().splitlines()
        stage = json.loads(text[-1]) if text else {}
        print(json.dumps({"stage": stage, "stations": stations}))
    return code

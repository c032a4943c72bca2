"""What is plugged in: every driver family's ``discover`` (``puppet devices``, ``puppet init``).

Families run in parallel, in the order their ``discover_order`` says: the
listening probes (sensor boards, OSC/VMC senders) first, then the ones that
ask (the Dynamixel ping) on the ports nobody recognised. ``--mock NAME`` starts
wire-level mocks first and adds their endpoints (a pty, a mock HID backend) to
what is probed, so the probes themselves run unchanged.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import tempfile
from collections.abc import Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from typing import Any

from puppet import mockhub, registry
from puppet.config.schema import Where, parse
from puppet.driver import Found, Scope
from puppet.errors import ConfigError, RegistryError

log = logging.getLogger("puppet.discover")


@dataclass(frozen=True)
class MockSpec:
    """A mock ``--mock NAME`` starts: its ``[[mocks]]`` kind and options, as a config writes them."""

    kind: str  # mockserver kind ("" for the UDP senders, which no config starts)
    name: str  # the ``[[mocks]] name`` and so ``mock:NAME``
    options: dict[str, Any] = field(default_factory=dict)
    comment: str = ""


MOCKS: dict[str, MockSpec] = {
    "hid": MockSpec(
        "hid", "pad",
        {"device": "ds4", "script": {
            "left_x": {"shape": "sine", "period_s": 6.0, "amplitude": 0.8},
            "left_y": {"shape": "sine", "period_s": 5.0, "amplitude": 0.5},
            "right_x": {"shape": "sine", "period_s": 4.0, "amplitude": 0.9},
            "right_y": {"shape": "sine", "period_s": 3.0, "amplitude": 0.6, "phase": 0.25},
            "r2": {"shape": "triangle", "period_s": 2.0, "amplitude": 0.5, "offset": 0.5},
        }},
        "a mock DualShock 4 whose sticks follow slow waves",
    ),
    "dynamixel": MockSpec(
        "dynamixel", "waldo-bus",
        {"ids": "1-3", "baud": 1_000_000, "motion": "sine", "amplitude_deg": 20.0,
         "period_s": 5.0, "check_baud": True},
        "an emulated Dynamixel bus (three XM430 servos swept like a waldo)",
    ),
    "serial": MockSpec(
        "serial", "pot-box", {"protocol": "csv", "pots": 4, "rate_hz": 100.0},
        "an emulated pot board printing t,p0,p1,p2,p3 lines",
    ),
    "midi": MockSpec(
        "midi", "faders", {"port": "puppet faders", "ccs": [1, 2, 3], "rate_hz": 50.0},
        "a mock MIDI fader box (CC 1-3)",
    ),
    "osc": MockSpec("udp_sender", "osc-sender", {"kind": "osc"}, "an OSC control surface on loopback"),
    "vmc": MockSpec("udp_sender", "vmc-sender", {"kind": "vmc"}, "a VMC performer on loopback"),
}  # fmt: skip
MOCK_ALIASES = {"serial_board": "serial", "gamepad": "hid", "waldo": "dynamixel"}


def parse_mock_names(text: str) -> list[str]:
    """``"hid,dynamixel"`` → known mock names, or a ConfigError naming the bad one."""
    names = []
    for raw in text.replace(" ", "").split(","):
        if not raw:
            continue
        name = MOCK_ALIASES.get(raw, raw)
        if name not in MOCKS:
            raise ConfigError("--mock", raw, "one of " + ", ".join(MOCKS))
        if name not in names:
            names.append(name)
    return names


@dataclass
class RunningMocks:
    """Mocks started for detection, the scope that sees them, and ``mock:NAME`` per address."""

    scope: Scope
    specs: list[MockSpec] = field(default_factory=list)
    aliases: dict[str, str] = field(default_factory=dict)  # endpoint address → "mock:NAME"
    marks: dict[str, str] = field(default_factory=dict)  # addresses kept, but from a mock
    _stops: list[Any] = field(default_factory=list)

    def stop(self) -> None:
        for stop in reversed(self._stops):
            with contextlib.suppress(Exception):
                stop()
        self._stops.clear()


@contextlib.contextmanager
def mocks_running(names: Sequence[str], scope: Scope) -> Iterator[RunningMocks]:
    run = RunningMocks(scope)
    tmp = tempfile.TemporaryDirectory(prefix="puppet-devices-")
    run._stops.append(tmp.cleanup)
    try:
        for name in names:
            spec = MOCKS[name]
            run.specs.append(spec)
            cls = registry.load("mockserver", spec.kind)
            options = dict(spec.options)
            if spec.kind == "dynamixel":
                options["by_id_dir"] = tmp.name
            opts = parse(cls.Options, options, Where(f"--mock {name}", "options"))
            mock = cls(spec.name, opts)
            endpoint = mock.start()
            run._stops.append(mock.stop)
            mockhub.publish(spec.name, endpoint)
            run._stops.append(lambda n=spec.name: mockhub.withdraw(n))
            alias = f"{mockhub.PREFIX}{spec.name}"
            if spec.kind in ("dynamixel", "serial"):
                scope.serial_ports.append(str(endpoint))
                run.aliases[str(endpoint)] = alias
            elif spec.kind == "hid":
                scope.hid_backends.append(alias)
            elif spec.kind == "midi":
                scope.midi_backends.append(endpoint["backend"])
                run.aliases[endpoint["port"]] = alias
            elif spec.kind == "udp_sender":
                (scope.osc_listen if name == "osc" else scope.vmc_listen).append(str(endpoint))
                run.marks[str(endpoint)] = alias
                # a config starting this sender again must send to the port its device listens on
                run.specs[-1] = replace(
                    spec, options={**spec.options, "port": int(str(endpoint).rsplit(":", 1)[1])}
                )
        yield run
    finally:
        run.stop()


def families() -> list[tuple[str, Any]]:
    """Every driver family that loads, with its class (a missing vendor library: left out)."""
    out = []
    for name in registry.names("driver"):
        if name == "signal":
            continue  # a script generator, not something one plugs in
        try:
            out.append((name, registry.load("driver", name)))
        except RegistryError as exc:
            log.debug("driver %s unavailable: %s", name, exc)
    return out


def _one(name: str, cls: Any, scope: Scope) -> list[Found]:
    try:
        discover = getattr(cls, "discover", None)
        if discover is None:
            found = [Found(name, s, s) for s in cls.detect()]
        else:
            found = list(discover(scope))
    except Exception as exc:  # a probe's failure is one line, the other families still report
        return [
            Found(name, "detection failed", "", ok=False, hints=[f"{type(exc).__name__}: {exc}"])
        ]
    for f in found:
        f.family = f.family or name
    return found


def discover_all(
    scope: Scope, aliases: dict[str, str] | None = None, marks: dict[str, str] | None = None
) -> list[Found]:
    """Every family's findings; ports one family recognised are not probed by later ones."""
    with _quiet_libraries():
        found = _discover_all(scope, aliases)
    for f in found:
        if f.address in (marks or {}):
            f.details["mock"] = (marks or {})[f.address]
    return found


@contextlib.contextmanager
def _quiet_libraries() -> Iterator[None]:
    """Vendor libraries complain while probing (python-can's missing DLLs, ALSA's missing
    sequencer on stderr from C): what they could not find shows as "none" anyway."""
    can_log = logging.getLogger("can")
    level = can_log.level
    can_log.setLevel(logging.ERROR)
    saved = -1
    try:
        if logging.getLogger("puppet").getEffectiveLevel() < logging.WARNING:
            raise OSError("-v: let them speak")
        sys.stderr.flush()
        saved = os.dup(2)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, 2)
        os.close(devnull)
    except OSError:
        saved = -1
    try:
        yield
    finally:
        if saved >= 0:
            os.dup2(saved, 2)
            os.close(saved)
        can_log.setLevel(level)


def _discover_all(scope: Scope, aliases: dict[str, str] | None) -> list[Found]:
    groups: dict[int, list[tuple[str, Any]]] = {}
    for name, cls in families():
        groups.setdefault(int(getattr(cls, "discover_order", 0)), []).append((name, cls))
    found: list[Found] = []
    for order in sorted(groups):
        batch = groups[order]
        with ThreadPoolExecutor(max_workers=len(batch)) as pool:
            results = list(pool.map(lambda nc: _one(nc[0], nc[1], scope), batch))
        for items in results:
            found += items
            scope.claimed.update(f.address for f in items if f.address)
    for f in found:  # a mock's endpoint → "mock:NAME", so the config finds it on the next run
        for key, value in list(f.options.items()):
            if isinstance(value, str) and value in (aliases or {}):
                f.options[key] = f.details["mock"] = (aliases or {})[value]
                if f.family == "midi":
                    f.options.pop("backend", None)  # "mock:NAME" names the backend too
        backend = f.options.get("backend")
        if isinstance(backend, str) and backend.startswith(mockhub.PREFIX):
            f.details["mock"] = backend
    return found


def text_report(found: Sequence[Found], scope: Scope) -> str:
    """The table ``puppet devices`` prints, family by family."""
    names = [n for n, _ in families()]
    lines = []
    for family in names:
        items = [f for f in found if f.family == family]
        if not items:
            lines.append(f"  {family:<10} none")
            continue
        for f in items:
            mark = "" if f.ok else "  \x21 "
            lines.append(f"  {family:<10} {f.name} — {f.address}{mark}")
            detail = _details_line(f)
            if detail:
                lines.append(f"  {'':<10}   {detail}")
            for h in f.hints:
                lines.append(f"  {'':<10}   → {h}")
    lines.append(
        "  (serial ports: listened to first, then sent one Dynamixel PING per baud rate only "
        "if silent; a PING changes nothing on a servo)"
    )
    return "\n".join(lines)


def _details_line(f: Found) -> str:
    d = f.details
    if f.family == "hid":
        rule = "udev rule installed" if d.get("udev_rule") else "udev rule not installed"
        serial = f" serial {d['serial']}" if d.get("serial") else ""
        return (
            f"{d.get('vid_pid')}{serial} usage {d.get('usage')} profile {d.get('profile')}; {rule}"
        )
    if f.family == "dynamixel":
        models = d.get("models", {})
        ids = ", ".join(f"{i} ({m})" for i, m in models.items()) if isinstance(models, dict) else ""
        return f"{d.get('baud')} baud, IDs {ids}"
    if f.family == "serial" and "protocol" in d:
        raw = d.get("fields")
        fields = ",".join(str(x) for x in raw) if isinstance(raw, list) else ""
        return f"{d.get('baud')} baud, {d.get('protocol')} lines ({fields}), {d.get('lines')} heard"
    if f.family in ("osc", "vmc") and "addresses" in d:
        addr = d.get("addresses")
        heard = ", ".join(str(a) for a in addr[:4]) if isinstance(addr, list) else ""
        return f"{d.get('datagrams')} datagrams: {heard}"
    return ""


def scope_from_args(args: Any) -> Scope:
    scope = Scope(
        serial_ports=list(getattr(args, "port", []) or []),
        listen_s=max(0.05, float(getattr(args, "listen_s", 1.0))),
        system=not getattr(args, "only_mocks", False),
    )
    if not scope.system:  # the default UDP ports are this machine's too: senders on it
        scope.osc_listen, scope.vmc_listen = [], []
    return scope


def detect(args: Any) -> tuple[list[Found], str, list[MockSpec]]:
    """``puppet devices``: start the asked-for mocks, probe everything, stop the mocks.
    Returns the findings, the report, and the mocks as a config would start them."""
    scope = scope_from_args(args)
    with mocks_running(parse_mock_names(getattr(args, "mock", "") or ""), scope) as run:
        found = discover_all(scope, run.aliases, run.marks)
    return found, text_report(found, scope), run.specs

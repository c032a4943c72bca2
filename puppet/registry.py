"""Names → implementations, imported lazily.

The core reaches ``drivers/`` and ``mocks/`` only through this table (plus the
``puppet.<kind>`` entry-point groups that third-party packages add), so a
missing vendor library never breaks ``import puppet``: it fails when, and only
when, a config names the device that needs it.

Kinds:

* ``driver``   – device drivers: ``Driver`` classes (see :mod:`puppet.driver`).
* ``output``   – sinks built from ``[[outputs]]`` config (servo output, streams, recorder).
* ``section``  – validators for optional top-level config sections (``ik``, ``record``, …).
* ``command``  – CLI command groups: a module with ``register(subparsers)``.
* ``mockserver`` – mocks the daemon starts from ``[[mocks]]`` (see ``puppet.sink.MockServer``).
* ``mock``     – standalone mocks for ``puppet mock NAME``: a ``main(argv) -> int``.
* ``bench``    – benchmark suites for ``puppet bench``: a ``run(quick: bool) -> dict``.
"""

from __future__ import annotations

import difflib
import functools
import importlib
from importlib.metadata import entry_points
from typing import Any

from puppet.errors import RegistryError

BUILTINS: dict[str, dict[str, str]] = {
    "driver": {
        "signal": "puppet.mocks.signal:SignalDriver",
        "dynamixel": "puppet.drivers.dynamixel.driver:DynamixelDriver",
        "hid": "puppet.drivers.hid.driver:HidDriver",
        "can": "puppet.drivers.can.driver:CanDriver",
        "serial": "puppet.drivers.serial_board.driver:SerialBoardDriver",
        "osc": "puppet.drivers.osc.driver:OscDriver",
        "vmc": "puppet.drivers.vmc.driver:VmcDriver",
        "midi": "puppet.drivers.midi.driver:MidiDriver",
        "station": "puppet.drivers.station.driver:StationDriver",
    },
    "output": {
        "dynamixel": "puppet.drivers.dynamixel.output:DynamixelServoOutput",
        "osc": "puppet.outputs.osc:OscOutput",
        "vmc": "puppet.outputs.vmc:VmcOutput",
        "foxglove": "puppet.outputs.foxglove:FoxgloveOutput",
        "pose": "puppet.network.pose:PoseSink",
        "take-control": "puppet.network.control:TakeControl",
        "recorder": "puppet.take.recorder:RecorderSink",
        "station": "puppet.outputs.station:StationOutput",
    },
    "section": {
        "ik": "puppet.ik.config:parse_ik_section",
        "record": "puppet.take.config:parse_record_section",
        "view": "puppet.view.config:parse_view_section",
        "deform": "puppet.deform.config:parse_deform_section",
        "dynamics": "puppet.dynamics.config:parse_dynamics_section",
        "retarget": "puppet.take.retarget_config:parse_retarget_section",
        "network": "puppet.network.section:parse_network_section",
    },
    "command": {
        "hid": "puppet.drivers.hid.cli",
        "take": "puppet.take.cli",
        "render": "puppet.view.cli",
        "play": "puppet.take.play_cli",
        "bench": "puppet.benchmarks.cli",
        "rig": "puppet.character.cli",
        "onboard": "puppet.onboard_cli",
        "calibrate": "puppet.calibrate.cli",
        "show": "puppet.network.show",
        "remote": "puppet.network.remote",
    },
    "mockserver": {
        "dynamixel": "puppet.mocks.dynamixel.server:DynamixelBusMock",
        "can": "puppet.mocks.can.server:CanNodeMock",
        "serial": "puppet.mocks.serial_board.server:SerialBoardMock",
        "hid": "puppet.mocks.hid.server:HidReplayMock",
        "midi": "puppet.mocks.midi.device:MidiDeviceMock",
        "udp_sender": "puppet.mocks.osc.sender:UdpSenderServer",
    },
    "mock": {
        "dynamixel": "puppet.mocks.dynamixel.cli:main",
        "can": "puppet.mocks.can.cli:main",
        "serial": "puppet.mocks.serial_board.cli:main",
        "hid": "puppet.mocks.hid.cli:main",
    },
    "bench": {
        "core": "puppet.benchmarks.core:run",
        "dynamixel": "puppet.benchmarks.dynamixel:run",
        "hid": "puppet.benchmarks.hid:run",
        "can": "puppet.benchmarks.can:run",
        "ik": "puppet.benchmarks.ik:run",
        "take": "puppet.benchmarks.take:run",
        "view": "puppet.benchmarks.view:run",
        "fuzz": "puppet.benchmarks.fuzz:run",
        "dynamics": "puppet.benchmarks.dynamics:run",
        "interop": "puppet.benchmarks.interop:run",
        "character": "puppet.benchmarks.character:run",
        "onboarding": "puppet.benchmarks.onboarding:run",
        "retarget": "puppet.benchmarks.retarget:run",
        "network": "puppet.benchmarks.network:run",
    },
}


@functools.cache
def _plugins(kind: str) -> tuple[tuple[str, str], ...]:
    # Scanning every installed distribution's entry points is slow; the set only
    # changes with an install, which a running process does not see anyway.
    return tuple((ep.name, ep.value) for ep in entry_points(group=f"puppet.{kind}"))


def _table(kind: str) -> dict[str, str]:
    table = dict(BUILTINS.get(kind, {}))
    for name, value in _plugins(kind):
        table.setdefault(name, value)
    return table


def names(kind: str) -> list[str]:
    """All names of one kind: built-ins plus entry points."""
    return sorted(_table(kind))


def target(kind: str, name: str) -> str:
    table = _table(kind)
    if name not in table:
        close = difflib.get_close_matches(name, table, n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise RegistryError(f"no {kind} named {name!r} (known: {', '.join(sorted(table))}){hint}")
    return table[name]


def load(kind: str, name: str) -> Any:
    """Import and return the object registered as ``kind``/``name``."""
    spec = target(kind, name)
    module_name, _, attr = spec.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise RegistryError(
            f"{kind} {name!r} needs module {module_name!r}, which failed to import: {exc}"
        ) from exc
    if not attr:
        return module
    try:
        return getattr(module, attr)
    except AttributeError as exc:
        raise RegistryError(f"{kind} {name!r}: {module_name} has no {attr!r}") from exc


def available(kind: str, name: str) -> bool:
    """True when the name resolves and imports (used by ``puppet devices``)."""
    try:
        load(kind, name)
    except RegistryError:
        return False
    return True

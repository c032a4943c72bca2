"""Key expressions: ``puppet/<stage>/<station>/<kind>``, one function per kind.

A stage name and a station name are single key chunks: no ``/``, no Zenoh
wildcard or special characters, so one station can never publish into (or
subscribe across) another's keys by its name.
"""

from __future__ import annotations

import re

ROOT = "puppet"
KINDS = ("channels", "targets", "health", "events", "control", "pose", "clock", "alive")
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}")


def valid_name(name: str) -> bool:
    """A stage or station name usable as one key chunk (letters, digits, ``_ . -``)."""
    return _NAME.fullmatch(name) is not None


def _key(stage: str, station: str, kind: str) -> str:
    for name in (stage, station):
        if not valid_name(name):
            raise ValueError(f"not a valid stage/station name for a key expression: {name!r}")
    return f"{ROOT}/{stage}/{station}/{kind}"


def channels(stage: str, station: str) -> str:
    """Raw device channels as read: a :mod:`puppet.network.codec` batch per tick."""
    return _key(stage, station, "channels")


def targets(stage: str, station: str) -> str:
    """Mapped binding targets: a codec batch per tick (channel ids are target names)."""
    return _key(stage, station, "targets")


def health(stage: str, station: str) -> str:
    """Device and output health: JSON, on change and once a second."""
    return _key(stage, station, "health")


def events(stage: str, station: str) -> str:
    """Tick events (markers, record start/stop, health changes): JSON."""
    return _key(stage, station, "events")


def control(stage: str, station: str) -> str:
    """Commands to a station (record start/stop, markers): JSON."""
    return _key(stage, station, "control")


def pose(stage: str, station: str) -> str:
    """Solved poses the stage publishes."""
    return _key(stage, station, "pose")


def clock(stage: str, station: str) -> str:
    """The station's clock queryable: a ping gets the station's time (ping/pong)."""
    return _key(stage, station, "clock")


def alive(stage: str, station: str) -> str:
    """The station's liveliness token: present while its session is (Zenoh liveliness)."""
    return _key(stage, station, "alive")


def every_station(stage: str, kind: str) -> str:
    """One kind for every station of a stage (``puppet/<stage>/*/<kind>``)."""
    if not valid_name(stage):
        raise ValueError(f"not a valid stage name for a key expression: {stage!r}")
    if kind not in KINDS:
        raise ValueError(f"unknown key kind {kind!r} (known: {', '.join(KINDS)})")
    return f"{ROOT}/{stage}/*/{kind}"


def parse(key: str) -> tuple[str, str, str] | None:
    """``(stage, station, kind)`` of a key this module makes, else None."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[0] != ROOT or parts[3] not in KINDS:
        return None
    if not (valid_name(parts[1]) and valid_name(parts[2])):
        return None
    return parts[1], parts[2], parts[3]

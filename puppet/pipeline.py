"""One tick of computation: channel frame → mapping → IK → layers → limits → FK → dynamics → FK.

Pure computation on the latest values: it never blocks on I/O and never raises
for device trouble. The daemon calls :meth:`Pipeline.step` from the loop; take
re-solve and playback call it offline with their own clock.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from puppet.channels import ChannelTable
from puppet.config.model import Config
from puppet.mapping import Mapping
from puppet.rig import DofKind, ForwardKinematics, Pose, Skeleton
from puppet.sink import Event, Tick
from puppet.types import DeviceStatus

ROTATIONAL_IK_SUFFIXES = frozenset({"rx", "ry", "rz", "swivel"})


class Layer(Protocol):
    """Overrides dofs after IK (take playback, layered passes)."""

    def apply(self, now: float, q: np.ndarray) -> None: ...


class IKReport(Protocol):
    """What one IK solve reports (``puppet.ik.stage.IkReport``)."""

    @property
    def converged(self) -> bool: ...

    @property
    def error(self) -> float: ...

    @property
    def iterations(self) -> int: ...


class IKStage(Protocol):
    coordinates: tuple[str, ...]
    values: np.ndarray

    def solve(self, pose: Pose, dt: float) -> IKReport: ...


def build_ik_stage(section: Any, skeleton: Skeleton) -> IKStage:
    from puppet.ik import build_ik  # type: ignore[attr-defined,unused-ignore]

    stage: IKStage = build_ik(section, skeleton)
    return stage


def build_dynamics_stage(sections: dict[str, Any], skeleton: Skeleton) -> Any:
    if not getattr(sections.get("dynamics"), "chains", ()):
        return None
    from puppet.dynamics.stage import DynamicsStage

    return DynamicsStage(sections["dynamics"], skeleton)


def section_targets(sections: dict[str, Any]) -> dict[str, float]:
    """Plain binding targets that config sections add (name → rest value): no dof, no IK."""
    found: dict[str, float] = {}
    for section in sections.values():
        if hasattr(section, "binding_targets"):
            found.update(section.binding_targets())
    return found


@dataclass
class StageTimes:
    """Seconds spent in each stage in the last tick."""

    mapping: float = 0.0
    ik: float = 0.0
    fk: float = 0.0
    names: tuple[str, ...] = field(default=("mapping", "ik", "fk"))


class Pipeline:
    def __init__(self, config: Config, channels: ChannelTable | None = None) -> None:
        self.config = config
        self.skeleton: Skeleton = config.skeleton()
        self.pose = Pose(self.skeleton)
        self.fk = ForwardKinematics(self.skeleton)
        self.channels = channels if channels is not None else ChannelTable()
        self.ik: IKStage | None = (
            build_ik_stage(config.sections["ik"], self.skeleton)
            if "ik" in config.sections
            else None
        )
        self.layers: list[Layer] = []
        self.dynamics = build_dynamics_stage(config.sections, self.skeleton)
        sk = self.skeleton
        ik_names = self.ik.coordinates if self.ik else ()
        dof_targets, ik_targets = [], []
        rest, rotational = [], []
        plain = section_targets(config.sections)
        for i, b in enumerate(config.bindings):
            if b.target in sk.dof_index:
                d = sk.dof_index[b.target]
                dof_targets.append((i, d))
                rest.append(float(sk.rest_q[d]))
                rotational.append(bool(sk.dof_kind[d] == DofKind.ROTATION))
            elif b.target in plain:
                # A section's own target (deform.<name>.amount): only tick.targets carries it.
                rest.append(plain[b.target])
                rotational.append(False)
            else:
                k = ik_names.index(b.target)
                ik_targets.append((i, k))
                rest.append(float(self.ik.values[k]) if self.ik else 0.0)
                # orientation goals and swivel angles are angles: degrees in config
                rotational.append(b.target.rsplit(".", 1)[-1] in ROTATIONAL_IK_SUFFIXES)
        self.mapping = Mapping(config.bindings, self.channels.index, rest, rotational)
        self._dof_b = np.array([i for i, _ in dof_targets], dtype=np.intp)
        self._dof_q = np.array([d for _, d in dof_targets], dtype=np.intp)
        self._ik_b = np.array([i for i, _ in ik_targets], dtype=np.intp)
        self._ik_k = np.array([k for _, k in ik_targets], dtype=np.intp)
        cap = self.channels.capacity
        self._frame = np.zeros(cap)
        self._fresh = np.zeros(cap, dtype=bool)
        self._last: float | None = None
        self.index = 0
        self.times = StageTimes()
        self.ik_report: IKReport | None = None
        self.devices: Sequence[DeviceStatus] = ()
        self._events: list[Event] = []
        self._events_lock = threading.Lock()  # events come from other threads (keys, sinks)
        self.tick = Tick(
            0,
            0.0,
            self.pose.q,
            self.pose.world,
            self.mapping.values,
            self._frame[:0],
            self._fresh[:0],
        )
        self.fk.compute(self.pose)

    def add_layer(self, layer: Layer) -> None:
        self.layers.append(layer)

    def post_event(self, event: Event) -> None:
        with self._events_lock:
            self._events.append(event)

    def step(self, now: float) -> Tick:
        dt = 1.0 / self.config.daemon.rate_hz if self._last is None else max(now - self._last, 1e-6)
        self._last = now
        t0 = time.perf_counter()
        n = len(self.channels)
        frame = self._frame[:n]
        with self.channels.lock:
            np.copyto(frame, self.channels.values[:n])
            self.channels.fresh(now, n, self._fresh)
            raw_seq = self.channels.seq
        fresh = self._fresh[:n]
        values = self.mapping.step(self._frame, self._fresh, now, dt)
        q = self.pose.q
        q[self._dof_q] = values[self._dof_b]
        t1 = time.perf_counter()
        if self.ik is not None:
            self.ik.values[self._ik_k] = values[self._ik_b]
            self.ik_report = self.ik.solve(self.pose, dt)
        t2 = time.perf_counter()
        for layer in self.layers:
            layer.apply(now, q)
        if self.dynamics is not None:
            self.dynamics.restore(q)
        self.skeleton.clamp(q)
        self.fk.compute(self.pose)
        if self.dynamics is not None:  # secondary motion on the animated pose (and its FK)
            self.dynamics.step(now, self.pose)
        t3 = time.perf_counter()
        self.times.mapping, self.times.ik, self.times.fk = t1 - t0, t2 - t1, t3 - t2
        tick = self.tick
        tick.index = self.index
        tick.time = now
        tick.channels = frame
        tick.fresh = fresh
        tick.devices = self.devices
        tick.raw_seq = raw_seq
        if self._events:
            with self._events_lock:
                tick.events, self._events = tuple(self._events), []
        elif tick.events:
            tick.events = ()
        self.index += 1
        return tick

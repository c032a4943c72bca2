"""Pipeline layers for playback and layered passes (``layer.apply(now, q)``).

The pipeline calls layers after IK and before limits and FK, so whatever a
layer writes is what the viewer, the servos and the recorder see: the
composite. Recording a pass therefore records the composite, and the next
pass layers over that.

* :class:`PlaybackLayer` – the take's joint values replace the live ones
  (all dofs, or chosen ones), with speed, start time and looping.
* :class:`PassLayer` – a layered pass: the take plays from ``pre_roll``
  seconds before ``punch_in``; from ``punch_in`` the *armed* dofs crossfade
  to the live performance over ``crossfade`` seconds, and at ``punch_out``
  crossfade back to the take. Unarmed dofs always play the take.

Dofs are matched by name between the take's rig and the live rig; arming
accepts joint names (all their dofs), dof names, and device channels (the
dofs of the bindings that read them). Crossfades follow a smoothstep weight:
a joint whose three rotation dofs (ball, or a free joint's rotation) are all
armed is slerped as one orientation, the shortest way round, and turned back
into its Euler angles nearest the per-dof blend; other dofs blend linearly.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from puppet.anim.quat import from_euler, slerp, to_euler
from puppet.anim.timewarp import smoothstep
from puppet.errors import TakeError
from puppet.rig.skeleton import DofKind, JointKind, Skeleton
from puppet.take.reader import Take

Array = npt.NDArray[np.float64]


class TakeSampler:
    """A take's solved joint values at any take time (linear between frames)."""

    def __init__(self, take: Take, skeleton: Skeleton) -> None:
        if len(take.times) == 0:
            raise TakeError(f"{take.path}: no solved frames to play")
        common = [d for d in take.dofs if d in skeleton.dof_index]
        if not common:
            raise TakeError(f"{take.path}: no dof of the take is in the live rig")
        self.times = take.times - take.times[0]
        self.duration = float(self.times[-1])
        self.live_index = np.array([skeleton.dof_index[d] for d in common], dtype=np.intp)
        cols = [take.dofs.index(d) for d in common]
        self.values = np.ascontiguousarray(take.q[:, cols])
        self.names = tuple(common)
        self._out = np.empty(len(common))

    def sample(self, t: float) -> Array:
        """Values of the common dofs at take time ``t`` (seconds from the first frame)."""
        ts = self.times
        if t <= 0 or len(ts) == 1:
            return self.values[0]
        if t >= self.duration:
            return self.values[-1]
        i = int(np.searchsorted(ts, t, side="right")) - 1
        w = (t - ts[i]) / (ts[i + 1] - ts[i])
        np.multiply(self.values[i], 1.0 - w, out=self._out)
        self._out += self.values[i + 1] * w
        return self._out


class PlaybackLayer:
    """Play a take into the rig: ``take time = start + (now - origin) · speed``."""

    def __init__(
        self,
        take: Take,
        skeleton: Skeleton,
        *,
        speed: float = 1.0,
        start: float = 0.0,
        loop: bool = False,
        dofs: Iterable[str] | None = None,
    ) -> None:
        if speed <= 0:
            raise TakeError("speed must be positive")
        self.sampler = TakeSampler(take, skeleton)
        self.speed, self.start, self.loop = speed, start, loop
        if not 0 <= start <= self.sampler.duration:
            raise TakeError(
                f"start {start} s is outside the take (0 … {self.sampler.duration:.3f} s)"
            )
        keep = np.ones(len(self.sampler.names), dtype=bool)
        if dofs is not None:
            wanted = set(dofs)
            keep = np.array([n in wanted for n in self.sampler.names])
        self._keep = keep
        self._index = self.sampler.live_index[keep]
        self.origin: float | None = None
        self.take_time = start

    def position(self, now: float) -> float:
        if self.origin is None:
            self.origin = now
        t = self.start + (now - self.origin) * self.speed
        d = self.sampler.duration
        if self.loop and d > 0:
            t = t % d
        return t

    def finished(self, now: float) -> bool:
        return (
            not self.loop
            and self.origin is not None
            and self.position(now) >= self.sampler.duration
        )

    def apply(self, now: float, q: np.ndarray) -> None:
        self.take_time = self.position(now)
        q[self._index] = self.sampler.sample(self.take_time)[self._keep]


def resolve_armed(names: Sequence[str], skeleton: Skeleton, config: Any = None) -> list[str]:
    """Dof names for joint names, dof names and device channels (via bindings)."""
    dofs: list[str] = []
    for name in names:
        found: list[str] = []
        if name in skeleton.index:
            j = skeleton.index[name]
            found = list(skeleton.dof_names[skeleton.dof_slices[j]])
        elif name in skeleton.dof_index:
            found = [name]
        elif config is not None:
            for b in getattr(config, "bindings", ()):
                channels = [b.channel] if b.channel else [i.channel for i in b.inputs]
                if name in channels and b.target in skeleton.dof_index:
                    found.append(b.target)
        if not found:
            raise TakeError(f"cannot arm {name!r}: not a joint, dof or bound channel of the rig")
        dofs += [d for d in found if d not in dofs]
    return dofs


def ball_groups(
    skeleton: Skeleton, names: Sequence[str], armed: set[str]
) -> list[tuple[str, npt.NDArray[np.intp]]]:
    """Joints with three armed rotation dofs: (order, columns ``(g, 3)`` into ``names``)."""
    where = {n: i for i, n in enumerate(names)}
    by_order: dict[str, list[list[int]]] = {}
    for spec in skeleton.joints:
        if spec.kind not in (JointKind.BALL, JointKind.FREE):
            continue
        rot = [d for d, kind, _ in spec.dofs() if kind is DofKind.ROTATION]
        if len(rot) == 3 and all(d in armed and d in where for d in rot):
            by_order.setdefault(spec.order, []).append([where[d] for d in rot])
    return [(o, np.array(c, dtype=np.intp)) for o, c in by_order.items()]


class PassLayer:
    """A layered pass over a take: armed dofs live between punch-in and punch-out."""

    def __init__(
        self,
        take: Take,
        skeleton: Skeleton,
        armed: Sequence[str],
        *,
        punch_in: float = 0.0,
        punch_out: float | None = None,
        pre_roll: float = 2.0,
        crossfade: float = 0.25,
        config: Any = None,
    ) -> None:
        self.sampler = TakeSampler(take, skeleton)
        self.armed = resolve_armed(armed, skeleton, config)
        self.punch_in = float(punch_in)
        self.punch_out = self.sampler.duration if punch_out is None else float(punch_out)
        if self.punch_out < self.punch_in:
            raise TakeError("punch-out before punch-in")
        self.pre_roll = max(0.0, float(pre_roll))
        self.crossfade = max(0.0, float(crossfade))
        armed_set = set(self.armed)
        self._armed = np.array([n in armed_set for n in self.sampler.names], dtype=bool)
        self._live = np.empty(len(self.sampler.names))
        self.balls = ball_groups(skeleton, self.sampler.names, armed_set)
        self.origin: float | None = None
        self.take_time = self.punch_in - self.pre_roll
        self.weight = 0.0

    def live_weight(self, t: float) -> float:
        """0 = take, 1 = live, for armed dofs at take time ``t``."""
        f = self.crossfade
        if f == 0:
            return 1.0 if self.punch_in <= t < self.punch_out else 0.0
        rise = float(smoothstep((t - self.punch_in) / f))
        fall = 1.0 - float(smoothstep((t - self.punch_out) / f))
        return min(rise, fall)

    def apply(self, now: float, q: np.ndarray) -> None:
        if self.origin is None:
            self.origin = now
        t = self.punch_in - self.pre_roll + (now - self.origin)
        self.take_time = t
        base = self.sampler.sample(t)
        idx = self.sampler.live_index
        w = self.live_weight(t)
        self.weight = w
        np.take(q, idx, out=self._live)
        blended = np.where(self._armed, base * (1.0 - w) + self._live * w, base)
        if 0.0 < w < 1.0:  # at the ends the linear blend is exactly the take or live
            for order, cols in self.balls:
                a = from_euler(base[cols], order)
                b = from_euler(self._live[cols], order)
                blended[cols] = to_euler(slerp(a, b, w), order, near=blended[cols])
        q[idx] = blended

    def finished(self, now: float) -> bool:
        return self.origin is not None and self.take_time >= max(
            self.sampler.duration, self.punch_out + self.crossfade
        )

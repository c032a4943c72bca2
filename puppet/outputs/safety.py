"""The servo safety envelope: what an animatronic output may command, step by step.

Pure numpy on joint-space arrays (radians or metres), one value per servo:

* soft limits are never exceeded, whatever the input (NaN and inf included);
* velocity ≤ ``max_velocity`` and |Δvelocity| ≤ ``max_acceleration``·dt every step;
* ``enable(present)`` starts from the servos' present positions (no jump);
* input lost for longer than ``input_timeout_s``: hold (brake to a stop) for
  ``hold_s``, then ramp to ``rest`` at ``rest_speed``;
* ``estop()`` freezes the command; the output turns torque off.

Braking law: a command may move at speed v this step only if it can still stop
before the goal and before each soft limit decelerating at ``a``. After this
step's displacement v·dt the discrete stopping distance is at most v²/(2a), so
v ≤ a·(√(dt² + 2d/a) − dt) for distance d. If that holds at one step it can
hold at the next within the acceleration window (see ``tests/dynamixel``),
so limits are met without ever violating the acceleration bound.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class Mode(enum.Enum):
    DISABLED = "disabled"
    TRACK = "track"  # following the input
    HOLD = "hold"  # input lost: braking to a stop, then holding
    RETURN = "return"  # input lost for long: ramping to rest
    ESTOP = "estop"


@dataclass(frozen=True)
class Limits:
    lower: Array
    upper: Array
    max_velocity: Array  # units/s, > 0
    max_acceleration: Array  # units/s², > 0
    rest: Array
    rest_speed: Array  # ≤ max_velocity
    input_timeout_s: float = 0.2
    hold_s: float = 1.0

    @classmethod
    def build(
        cls,
        lower: object,
        upper: object,
        max_velocity: object,
        max_acceleration: object,
        rest: object | None = None,
        rest_speed: object | None = None,
        input_timeout_s: float = 0.2,
        hold_s: float = 1.0,
    ) -> Limits:
        lo = np.asarray(lower, dtype=np.float64).ravel()
        n = lo.size
        hi = _vec(upper, n)
        vmax = _vec(max_velocity, n)
        amax = _vec(max_acceleration, n)
        if np.any(hi < lo) or not np.all(np.isfinite(lo)) or not np.all(np.isfinite(hi)):
            raise ValueError("soft limits must be finite with lower ≤ upper")
        if np.any(vmax <= 0) or np.any(amax <= 0) or not np.all(np.isfinite(vmax * amax)):
            raise ValueError("velocity and acceleration limits must be finite and > 0")
        r = np.clip(_vec(rest if rest is not None else (lo + hi) / 2, n), lo, hi)
        rs = np.minimum(_vec(rest_speed if rest_speed is not None else vmax / 2, n), vmax)
        if np.any(rs <= 0):
            raise ValueError("rest_speed must be > 0")
        return cls(lo, hi, vmax, amax, r, rs, float(input_timeout_s), float(hold_s))

    @property
    def size(self) -> int:
        return int(self.lower.size)


def _vec(value: object, n: int) -> Array:
    a = np.asarray(value, dtype=np.float64).ravel()
    if a.size == 1:
        return np.full(n, float(a[0]))
    if a.size != n:
        raise ValueError(f"expected {n} values, got {a.size}")
    return a.copy()


def stop_speed(distance: Array, dt: float, accel: Array) -> Array:
    """The fastest speed that still stops within ``distance`` (≥ 0) after this step."""
    d = np.maximum(distance, 0.0)
    return accel * (np.sqrt(dt * dt + 2.0 * d / accel) - dt)  # type: ignore[no-any-return]


class SafetyEnvelope:
    """Turns targets (or their absence) into safe position commands, one step at a time."""

    def __init__(self, limits: Limits) -> None:
        self.limits = limits
        n = limits.size
        self.position: Array = limits.rest.copy()
        self.velocity: Array = np.zeros(n)
        self.goal: Array = limits.rest.copy()
        self.mode = Mode.DISABLED
        self.last_input = -np.inf
        self._lost_since = np.inf
        self.out_of_range = np.zeros(n, dtype=bool)

    def enable(self, present: object, now: float) -> NDArray[np.bool_]:
        """Start from the present positions; returns which were outside the soft limits.

        Those are clipped into range (the one place a step can be larger than
        the velocity limit: commanding outside the limits is never allowed).
        """
        lim = self.limits
        p = _vec(present, lim.size)
        p = np.where(np.isfinite(p), p, lim.rest)
        self.out_of_range = (p < lim.lower) | (p > lim.upper)
        self.position = np.clip(p, lim.lower, lim.upper)
        self.velocity = np.zeros(lim.size)
        self.goal = self.position.copy()
        self.mode = Mode.HOLD
        self.last_input = now
        self._lost_since = now
        return self.out_of_range.copy()

    def estop(self) -> None:
        self.mode = Mode.ESTOP
        self.velocity[:] = 0.0

    @property
    def enabled(self) -> bool:
        return self.mode not in (Mode.DISABLED, Mode.ESTOP)

    def step(self, dt: float, target: Array | None, now: float) -> Array:
        """One command (a view of ``self.position``; copy to keep it)."""
        lim = self.limits
        if not self.enabled or dt <= 0:
            return self.position
        speed_cap = lim.max_velocity
        # ndarray methods and ufuncs, not np.all / np.clip / np.where: their Python
        # wrappers cost more than the arithmetic on a few joints
        fresh = target is not None and bool(np.isfinite(target).all())
        if fresh:
            assert target is not None
            self.goal = np.minimum(np.maximum(target, lim.lower), lim.upper)
            self.mode = Mode.TRACK
            self.last_input = now
        elif now - self.last_input > lim.input_timeout_s:
            lost = now - self.last_input - lim.input_timeout_s
            if lost <= lim.hold_s:
                if self.mode is not Mode.HOLD:
                    self.mode = Mode.HOLD
                    self.goal = self.position.copy()
            else:
                self.mode = Mode.RETURN
                self.goal = lim.rest.copy()
                speed_cap = lim.rest_speed
        elif self.mode is Mode.HOLD:
            pass  # just enabled, no input yet: hold where we are
        # TRACK with a short gap: keep going to the last goal
        a = lim.max_acceleration
        pos, vel = self.position, self.velocity
        error = self.goal - pos
        desired = np.sign(error) * np.minimum(speed_cap, stop_speed(np.abs(error), dt, a))
        # close enough to arrive this step: arrive exactly
        np.copyto(desired, error / dt, where=np.abs(error) <= np.abs(desired) * dt)
        lo_v = np.maximum(
            vel - a * dt, np.maximum(-lim.max_velocity, -stop_speed(pos - lim.lower, dt, a))
        )
        hi_v = np.minimum(
            vel + a * dt, np.minimum(lim.max_velocity, stop_speed(lim.upper - pos, dt, a))
        )
        hi_v = np.maximum(hi_v, lo_v)  # rounding only: the braking law keeps them ordered
        new_v = np.minimum(np.maximum(desired, lo_v), hi_v)
        new_pos = np.minimum(np.maximum(pos + new_v * dt, lim.lower), lim.upper)
        self.velocity = (new_pos - pos) / dt
        self.position = new_pos
        return self.position

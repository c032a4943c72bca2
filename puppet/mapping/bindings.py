"""Bindings: channels → rig parameters, compiled into one vectorised mapping.

A binding targets a joint degree of freedom (``"elbow_l"``, ``"head.y"``) or an
IK target coordinate (``"ik.hand_l.x"``). Values flow through the stages in
:mod:`puppet.mapping.stages` in their fixed order, then a smoothing filter;
when an input goes stale the binding holds its last value for ``hold_s`` and
then eases to its rest value over ``ease_s``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

from puppet.config.model import BindingConfig
from puppet.mapping import stages
from puppet.mapping.smoothing import Ema, Filter, OneEuro, Slew, Spring


class Mapping:
    """All bindings of a config; ``step`` maps a channel frame to target values."""

    def __init__(
        self,
        bindings: Sequence[BindingConfig],
        channel_index: Callable[[str], int],
        rest_values: Sequence[float],
        rotational: Sequence[bool],
    ) -> None:
        """``rest_values``: each target's rest in internal units; ``rotational``: per binding."""
        n = len(bindings)
        self.n = n
        self.names = tuple(b.target for b in bindings)
        src, owner, weight = [], [], []
        for i, b in enumerate(bindings):
            for inp in b.sources:
                src.append(channel_index(inp.channel))
                owner.append(i)
                weight.append(inp.weight)
        self.src = np.array(src, dtype=np.intp)
        self.owner = np.array(owner, dtype=np.intp)
        self.weight = np.array(weight, dtype=float)

        def col(f: Callable[[BindingConfig], float]) -> np.ndarray:
            return np.array([f(b) for b in bindings], dtype=float)

        # Factor from the binding's unit to internal units (radians, metres).
        self.to_internal = np.array(
            [
                math.pi / 180.0 if rot and b.unit in ("", "deg") else 1.0
                for b, rot in zip(bindings, rotational)
            ]
        )
        cal = [b.calibrate for b in bindings]
        self.in_min = np.array([c.in_min if c else -1.0 for c in cal])
        self.in_max = np.array([c.in_max if c else 1.0 for c in cal])
        self.center = np.array(
            [
                (c.center if c.center is not None else (c.in_min + c.in_max) / 2) if c else 0.0
                for c in cal
            ]
        )
        # A descending input range (in_min > in_max) works: normalise by sign.
        self._flip = np.where(self.in_min > self.in_max, -1.0, 1.0)
        lo_in = np.minimum(self.in_min, self.in_max)
        hi_in = np.maximum(self.in_min, self.in_max)
        self.in_min, self.in_max = lo_in, hi_in
        self.out_min = np.array([c.out_min if c else -1.0 for c in cal])
        self.out_max = np.array([c.out_max if c else 1.0 for c in cal])
        self.dead = col(lambda b: min(b.deadband, 0.999))
        self.sign = col(lambda b: -1.0 if b.invert else 1.0) * self._flip
        self.expo_amount = col(
            lambda b: b.curve.amount if b.curve and b.curve.kind == "expo" else 0.0
        )
        self.power_idx = np.array(
            [i for i, b in enumerate(bindings) if b.curve and b.curve.kind == "power"],
            dtype=np.intp,
        )
        self.power_exp = np.array([bindings[i].curve.exponent for i in self.power_idx])  # type: ignore[union-attr]
        self.rate_idx = np.array([i for i, b in enumerate(bindings) if b.rate], dtype=np.intp)
        rates = [bindings[i].rate for i in self.rate_idx]
        self.rate_speed = np.array([r.speed for r in rates if r])
        self.rate_lo = np.array([r.min for r in rates if r])
        self.rate_hi = np.array([r.max for r in rates if r])
        self.rate_pos = np.array([r.start for r in rates if r], dtype=float)
        self.clamp_lo = col(lambda b: b.clamp[0] if b.clamp else -math.inf)
        self.clamp_hi = col(lambda b: b.clamp[1] if b.clamp else math.inf)
        self.filters: list[Filter] = _build_filters(bindings)
        self.hold_s = col(lambda b: b.stale.hold_s)
        self.ease_s = col(lambda b: max(b.stale.ease_s, 1e-9))
        rest_user = np.array(rest_values, dtype=float) / np.where(
            self.to_internal == 0, 1, self.to_internal
        )
        self.rest = np.array(
            [
                b.stale.rest if b.stale.rest is not None else rest_user[i]
                for i, b in enumerate(bindings)
            ]
        )
        self.stale_since = np.full(n, math.nan)
        self.held = np.zeros(n)
        self.out = np.zeros(n)  # last output, user units
        self.values = np.zeros(n)  # last output, internal units
        self.stale = np.zeros(n, dtype=bool)
        # Stages no binding uses are skipped: identity parameters would give the
        # same result, but every numpy call costs a microsecond or more.
        self._single = len(self.src) == n and bool(np.all(self.weight == 1.0))
        # Only calibrated bindings are normalised and scaled: an uncalibrated one
        # passes its device's units through (radians from a waldo, degrees from an IMU).
        self.cal_idx = np.array([i for i, c in enumerate(cal) if c is not None], dtype=np.intp)
        self._all_calibrated = len(self.cal_idx) == n
        self._use_deadband = bool(np.any(self.dead > 0))
        self._use_invert = bool(np.any(self.sign < 0))
        self._use_expo = bool(np.any(self.expo_amount > 0))
        self._use_clamp = bool(
            np.any(np.isfinite(self.clamp_lo)) or np.any(np.isfinite(self.clamp_hi))
        )

    def step(self, channels: np.ndarray, fresh: np.ndarray, now: float, dt: float) -> np.ndarray:
        """Map one frame; returns target values in internal units (a reused array)."""
        if self.n == 0:
            return self.values
        if self._single:
            x = channels[self.src]
            stale = ~fresh[self.src]
        else:
            x = stages.weighted_sum(channels, self.src, self.owner, self.weight, self.n)
            stale = np.bincount(self.owner, weights=~fresh[self.src], minlength=self.n) > 0
        ci = self.cal_idx
        if self._all_calibrated:
            x = stages.normalise(x, self.in_min, self.center, self.in_max)
        elif len(ci):
            x[ci] = stages.normalise(x[ci], self.in_min[ci], self.center[ci], self.in_max[ci])
        if self._use_deadband:
            x = stages.deadband(x, self.dead)
        if self._use_invert:
            x = stages.invert(x, self.sign)
        if self._use_expo:
            x = stages.expo(x, self.expo_amount)
        if len(self.power_idx):
            x[self.power_idx] = stages.power(x[self.power_idx], self.power_exp)
        if self._all_calibrated:
            x = stages.scale(x, self.out_min, self.out_max)
        elif len(ci):
            x[ci] = stages.scale(x[ci], self.out_min[ci], self.out_max[ci])
        if len(self.rate_idx):
            # A stale stick stops the integrator instead of driving it.
            drive = np.where(stale[self.rate_idx], 0.0, x[self.rate_idx])
            stages.rate(self.rate_pos, drive, self.rate_speed, self.rate_lo, self.rate_hi, dt)
            x[self.rate_idx] = self.rate_pos
        if self._use_clamp:
            x = stages.clamp(x, self.clamp_lo, self.clamp_hi)
        if stale.any() or self.stale.any():
            x = self._stale(x, stale, now)
        for f in self.filters:
            f.apply(x, dt)
        self.out[:] = x
        np.multiply(x, self.to_internal, out=self.values)
        return self.values

    def _stale(self, x: np.ndarray, stale: np.ndarray, now: float) -> np.ndarray:
        went_stale = stale & ~self.stale
        self.stale_since[went_stale] = now
        self.held[went_stale] = self.out[went_stale]
        self.stale_since[~stale] = math.nan
        self.stale = stale
        if not stale.any():
            return x
        age = now - self.stale_since[stale]
        u = stages.smoothstep((age - self.hold_s[stale]) / self.ease_s[stale])
        held = self.held[stale]
        x[stale] = held + (self.rest[stale] - held) * u
        if len(self.rate_idx):
            # Keep integrators where the eased value is, so recovery is continuous.
            r_stale = stale[self.rate_idx]
            self.rate_pos[r_stale] = x[self.rate_idx][r_stale]
        return x


def _build_filters(bindings: Sequence[BindingConfig]) -> list[Filter]:
    by_kind: dict[str, list[int]] = {}
    for i, b in enumerate(bindings):
        by_kind.setdefault(b.smoothing.kind, []).append(i)
    filters: list[Filter] = []
    for kind, members in by_kind.items():
        idx = np.array(members, dtype=np.intp)
        s = [bindings[i].smoothing for i in members]
        if kind == "one_euro":
            filters.append(
                OneEuro(
                    idx,
                    np.array([c.min_cutoff for c in s]),
                    np.array([c.beta for c in s]),
                    np.array([c.d_cutoff for c in s]),
                )
            )
        elif kind == "ema":
            filters.append(Ema(idx, np.array([c.alpha for c in s])))
        elif kind == "slew":
            filters.append(Slew(idx, np.array([c.max_rate for c in s])))
        elif kind == "spring":
            filters.append(Spring(idx, np.array([c.frequency for c in s])))
    return filters

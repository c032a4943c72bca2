"""Keyed tracks for camera animation, with cuts and constant-speed travel.

A :class:`Track` holds keys ``(time, value vector)`` and evaluates them with a
smooth spline (Catmull-Rom through the keys, the lecture's default for camera
moves), linear or step interpolation. The spline math lives in
:func:`evaluate`, one call the curves library (``puppet.anim.curves``) can stand
behind once it is available; the Track API does not change.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

Kind = Literal["smooth", "linear", "step"]
# Chord-table samples per key segment for arc-length reparameterisation.
CHORDS_PER_SEGMENT = 64


def evaluate(kind: Kind, times: np.ndarray, values: np.ndarray, t: float) -> np.ndarray:
    """Interpolate keys ``values[i]`` at ``times[i]`` (strictly increasing) at time ``t``.

    Outside the keyed range the end keys hold. ``smooth`` is a non-uniform
    Catmull-Rom spline (cubic Hermite with central-difference tangents, one-sided
    at the ends): C1, passes through every key.
    """
    return np.array(_evaluate(kind, times, values, t), dtype=float)


def _evaluate(kind: Kind, times: np.ndarray, values: np.ndarray, t: float) -> Any:
    n = len(times)
    if n == 1 or t <= times[0]:
        return values[0].copy()
    if t >= times[-1]:
        return values[-1].copy()
    i = bisect.bisect_right(times.tolist(), t) - 1
    t0, t1 = float(times[i]), float(times[i + 1])
    h = t1 - t0
    u = (t - t0) / h
    p0, p1 = values[i], values[i + 1]
    if kind == "step":
        return p0.copy()
    if kind == "linear":
        return p0 + (p1 - p0) * u
    m0 = _tangent(times, values, i)
    m1 = _tangent(times, values, i + 1)
    u2, u3 = u * u, u * u * u
    h00 = 2 * u3 - 3 * u2 + 1
    h10 = u3 - 2 * u2 + u
    h01 = -2 * u3 + 3 * u2
    h11 = u3 - u2
    return h00 * p0 + h10 * h * m0 + h01 * p1 + h11 * h * m1


def _tangent(times: np.ndarray, values: np.ndarray, i: int) -> np.ndarray:
    n = len(times)
    lo, hi = max(i - 1, 0), min(i + 1, n - 1)
    return np.asarray((values[hi] - values[lo]) / (times[hi] - times[lo]))


@dataclass
class Track:
    """Keys of one animated camera parameter (a position, a look-at point, a FOV)."""

    times: np.ndarray
    values: np.ndarray  # (n_keys, k)
    kind: Kind = "smooth"
    _tables: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = field(
        default_factory=dict, repr=False
    )

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=float).reshape(-1)
        self.values = np.asarray(self.values, dtype=float).reshape(len(self.times), -1)
        if len(self.times) == 0:
            raise ValueError("a track needs at least one key")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("key times must be strictly increasing")

    @classmethod
    def of(
        cls, keys: Sequence[tuple[float, Sequence[float] | float]], kind: Kind = "smooth"
    ) -> Track:
        times = [k[0] for k in keys]
        values = [np.atleast_1d(np.asarray(k[1], dtype=float)) for k in keys]
        return cls(np.array(times), np.array(values), kind)

    def _shot(self, t: float, cuts: Sequence[float]) -> tuple[int, int]:
        """Index range [lo, hi) of the keys inside the shot that contains ``t``."""
        start = max((c for c in cuts if c <= t), default=-np.inf)
        end = min((c for c in cuts if c > t), default=np.inf)
        lo = int(np.searchsorted(self.times, start, side="left"))
        hi = int(np.searchsorted(self.times, end, side="left"))
        if lo == hi:  # no key in this shot: hold the last key before it (or the first)
            lo = max(lo - 1, 0)
            hi = lo + 1
        return lo, hi

    def at(self, t: float, cuts: Sequence[float] = ()) -> np.ndarray:
        lo, hi = self._shot(t, cuts)
        return evaluate(self.kind, self.times[lo:hi], self.values[lo:hi], t)

    def at_constant_speed(self, t: float, cuts: Sequence[float] = ()) -> np.ndarray:
        """The point that has travelled the same fraction of the shot's path length
        as ``t`` of its time span: constant speed between the first and last key."""
        lo, hi = self._shot(t, cuts)
        if hi - lo < 2:
            return self.at(t, cuts)
        params, lengths = self._chord_table(lo, hi)
        t0, t1 = float(self.times[lo]), float(self.times[hi - 1])
        frac = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        total = float(lengths[-1])
        if total <= 0.0:
            return np.array(self.values[lo])
        # Linear interpolation along chords (the lecture's real-time scheme).
        u = float(np.interp(frac * total, lengths, params))
        return evaluate(self.kind, self.times[lo:hi], self.values[lo:hi], u)

    def _chord_table(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        key = (lo, hi)
        if key not in self._tables:
            times = self.times[lo:hi]
            values = self.values[lo:hi]
            params = np.linspace(times[0], times[-1], CHORDS_PER_SEGMENT * (hi - lo - 1) + 1)
            pts = np.array([evaluate(self.kind, times, values, float(p)) for p in params])
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            self._tables[key] = (params, np.concatenate([[0.0], np.cumsum(seg)]))
        return self._tables[key]

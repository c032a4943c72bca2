"""Keyed tracks for camera animation, with cuts and constant-speed travel.

A :class:`Track` holds keys ``(time, value vector)`` and evaluates them through
the curves library (:mod:`puppet.anim.curves`): ``smooth`` is a time-keyed
Catmull-Rom spline (Kochanek–Bartels with zero tension, continuity and bias),
the usual default for camera moves; ``beta`` is a Beta-spline through the keys
as control points (bias β1 and tension β2: automatic G2 continuity, a path that
passes near rather than through the inner keys); ``linear`` and ``step`` are
there for mechanical moves and holds. Keys between two cuts form one shot; no curve
reaches across a cut, so a cut is an instantaneous change of scene.

Constant speed along a motion path uses the library's arc-length
reparameterisation (Gauss–Legendre quadrature, Newton inversion).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from puppet.anim import curves
from puppet.anim.arclength import ArcLength

Kind = Literal["smooth", "linear", "step", "beta"]


def make_curve(
    kind: Kind, times: np.ndarray, values: np.ndarray, beta: tuple[float, float] = (1.0, 0.0)
) -> Any:
    """A callable ``f(t) -> (k,)`` through the keys; the end keys hold outside them.

    ``beta``: a Beta-spline's (bias, tension)."""
    if len(times) == 1:
        return curves.Step(times, values)
    if kind == "step":
        return curves.Step(times, values)
    if kind == "linear":
        return curves.Linear(times, values)
    if kind == "beta":
        return curves.BetaSpline(times, values, *beta)
    return curves.catmull_rom_function(times, values)


class _TimeCurve:
    """A function curve seen as a parametric curve over its key times (for arc length)."""

    def __init__(self, curve: Any, times: np.ndarray) -> None:
        self._curve = curve
        self._times = times

    @property
    def domain(self) -> tuple[float, float]:
        return float(self._times[0]), float(self._times[-1])

    @property
    def breaks(self) -> np.ndarray:
        return self._times

    # Function curves take 1-D time arrays; quadrature asks with 2-D ones: flatten.
    def __call__(self, u: Any) -> np.ndarray:
        ua = np.asarray(u, dtype=float)
        out = np.asarray(self._curve(ua.reshape(-1)))
        return out.reshape(ua.shape + out.shape[1:])

    def derivative(self, u: Any) -> np.ndarray:
        ua = np.asarray(u, dtype=float)
        out = np.asarray(self._curve.derivative(ua.reshape(-1)))
        return out.reshape(ua.shape + out.shape[1:])


@dataclass
class Track:
    """Keys of one animated camera parameter (a position, a look-at point, a FOV)."""

    times: np.ndarray
    values: np.ndarray  # (n_keys, k)
    kind: Kind = "smooth"
    beta: tuple[float, float] = (1.0, 0.0)  # a ``beta`` track's (bias, tension)
    _curves: dict[tuple[int, int], Any] = field(default_factory=dict, repr=False)
    _arcs: dict[tuple[int, int], ArcLength] = field(default_factory=dict, repr=False)

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=float).reshape(-1)
        self.values = np.asarray(self.values, dtype=float).reshape(len(self.times), -1)
        if len(self.times) == 0:
            raise ValueError("a track needs at least one key")
        if np.any(np.diff(self.times) <= 0):
            raise ValueError("key times must be strictly increasing")

    @classmethod
    def of(
        cls,
        keys: Sequence[tuple[float, Sequence[float] | float]],
        kind: Kind = "smooth",
        beta: tuple[float, float] = (1.0, 0.0),
    ) -> Track:
        times = [k[0] for k in keys]
        values = [np.atleast_1d(np.asarray(k[1], dtype=float)) for k in keys]
        return cls(np.array(times), np.array(values), kind, beta)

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

    def _curve(self, lo: int, hi: int) -> Any:
        key = (lo, hi)
        if key not in self._curves:
            self._curves[key] = make_curve(
                self.kind, self.times[lo:hi], self.values[lo:hi], self.beta
            )
        return self._curves[key]

    def at(self, t: float, cuts: Sequence[float] = ()) -> np.ndarray:
        lo, hi = self._shot(t, cuts)
        return np.array(self._curve(lo, hi)(t), dtype=float).reshape(-1)

    def at_constant_speed(self, t: float, cuts: Sequence[float] = ()) -> np.ndarray:
        """The point that has travelled the same fraction of the shot's path length
        as ``t`` of its time span: constant speed between the shot's first and last key."""
        lo, hi = self._shot(t, cuts)
        if hi - lo < 2 or self.kind == "step":
            return self.at(t, cuts)
        key = (lo, hi)
        if key not in self._arcs:
            self._arcs[key] = ArcLength(_TimeCurve(self._curve(lo, hi), self.times[lo:hi]))
        arc = self._arcs[key]
        t0, t1 = float(self.times[lo]), float(self.times[hi - 1])
        frac = min(max((t - t0) / (t1 - t0), 0.0), 1.0)
        return np.array(arc.point_at(frac * arc.total), dtype=float).reshape(-1)

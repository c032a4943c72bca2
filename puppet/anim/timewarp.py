"""Velocity control: reparameterise time, ``τ = f(t)``, then evaluate ``p(f(t))``.

Ease curves map normalised time [0, 1] onto itself with zero slope at the ends
(ease in / ease out); :class:`TimeWarp` is a custom, monotone warp through
keys; :class:`Warped` applies any warp to any curve.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from puppet.anim.curves import Hermite

Array = npt.NDArray[np.float64]
Warp = Callable[[npt.ArrayLike], Array]


def smoothstep(u: npt.ArrayLike) -> Array:
    """Cubic ease in and out: ``3u² - 2u³``."""
    x = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return np.asarray(x * x * (3.0 - 2.0 * x))


def sine_ease(u: npt.ArrayLike) -> Array:
    """Ease in and out along half a cosine: ``(1 - cos πu) / 2``."""
    x = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return np.asarray((1.0 - np.cos(np.pi * x)) / 2.0)


def ease_in_out(ease_in: float = 0.25, ease_out: float = 0.25) -> Warp:
    """Constant acceleration for ``ease_in``, cruise, constant deceleration for ``ease_out``.

    Both are fractions of the interval; the velocity is a trapezoid whose
    area is 1, so the warp runs exactly from 0 to 1.
    """
    k1, k2 = float(ease_in), 1.0 - float(ease_out)
    if not (0.0 <= k1 <= k2 <= 1.0):
        raise ValueError("need 0 ≤ ease_in, ease_out and ease_in + ease_out ≤ 1")
    v0 = 2.0 / (1.0 + k2 - k1)

    def warp(u: npt.ArrayLike) -> Array:
        t = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
        acc = v0 * t * t / (2 * k1) if k1 > 0 else np.zeros_like(t)
        cruise = v0 * k1 / 2 + v0 * (t - k1)
        d = t - k2
        dec = v0 * k1 / 2 + v0 * (k2 - k1) + v0 * (d - d * d / (2 * (1 - k2))) if k2 < 1 else cruise
        return np.asarray(np.where(t < k1, acc, np.where(t <= k2, cruise, dec)))

    return warp


class TimeWarp:
    """A custom monotone warp through keys ``(t_i, τ_i)`` (both increasing).

    Fritsch–Carlson tangents keep the cubic Hermite warp monotone, so motion
    never runs backwards; outside the keys it continues at unit speed.
    """

    def __init__(self, times: npt.ArrayLike, warped: npt.ArrayLike) -> None:
        t = np.asarray(times, dtype=float)
        w = np.asarray(warped, dtype=float)
        if len(t) < 2 or len(t) != len(w) or np.any(np.diff(t) <= 0) or np.any(np.diff(w) < 0):
            raise ValueError("need ≥ 2 keys, times strictly increasing, warped non-decreasing")
        h = np.diff(t)
        delta = np.diff(w) / h
        m = np.empty_like(t)
        m[0], m[-1] = delta[0], delta[-1]
        m[1:-1] = np.where(delta[:-1] * delta[1:] > 0, (delta[:-1] + delta[1:]) / 2, 0.0)
        for k in range(len(delta)):
            if delta[k] == 0:
                m[k] = m[k + 1] = 0.0
                continue
            a, b = m[k] / delta[k], m[k + 1] / delta[k]
            r = a * a + b * b
            if r > 9:  # Fritsch–Carlson: stay inside the monotone region
                s = 3 / np.sqrt(r)
                m[k], m[k + 1] = s * a * delta[k], s * b * delta[k]
        self._curve = Hermite(t, w, m)
        self.times, self.warped = t, w

    def __call__(self, t: npt.ArrayLike) -> Array:
        ta = np.asarray(t, dtype=float)
        inside = self._curve(ta)
        lo = self.warped[0] + (ta - self.times[0])
        hi = self.warped[-1] + (ta - self.times[-1])
        return np.asarray(
            np.where(ta < self.times[0], lo, np.where(ta > self.times[-1], hi, inside))
        )


def over(warp: Warp, t0: float, t1: float) -> Warp:
    """Scale a normalised warp to the interval [t0, t1] (time in, time out)."""

    def scaled(t: npt.ArrayLike) -> Array:
        ta = np.asarray(t, dtype=float)
        u = (ta - t0) / (t1 - t0)
        return np.asarray(np.where((u >= 0) & (u <= 1), t0 + warp(u) * (t1 - t0), ta))

    return scaled


class Warped:
    """``curve(warp(t))``: the same path, a different rate along it."""

    def __init__(self, curve: Callable[[npt.ArrayLike], Array], warp: Warp) -> None:
        self.curve = curve
        self.warp = warp

    def __call__(self, t: npt.ArrayLike) -> Array:
        return self.curve(self.warp(t))

"""Mapping stages as vectorised functions over all bindings at once.

Each stage takes arrays with one entry per binding; a binding that does not
use a stage carries identity parameters (deadband 0, expo 0, clamp ±inf), so
one numpy call serves every binding and the per-tick cost does not grow with
the number of stage kinds in use.

The fixed order, from raw input to target value::

    weighted sum → normalise (calibrate in) → deadband → invert → curve
      → scale (calibrate out) → rate → clamp → smoothing → stale hold/ease
"""

from __future__ import annotations

import numpy as np


def weighted_sum(
    channels: np.ndarray, src: np.ndarray, owner: np.ndarray, weight: np.ndarray, n: int
) -> np.ndarray:
    """Several channels onto one target: ``out[b] = Σ weight·channel`` over b's inputs."""
    return np.bincount(owner, weights=channels[src] * weight, minlength=n)


def normalise(
    x: np.ndarray, in_min: np.ndarray, center: np.ndarray, in_max: np.ndarray
) -> np.ndarray:
    """Device range → −1..1, piecewise linear through the centre, clipped."""
    lo = (x - center) / (center - in_min)
    hi = (x - center) / (in_max - center)
    return np.clip(np.where(x < center, lo, hi), -1.0, 1.0)


def deadband(x: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Zero inside ±width, rescaled outside so that ±1 still reaches ±1 (continuous)."""
    mag = np.maximum(np.abs(x) - width, 0.0) / (1.0 - width)
    return np.copysign(mag, x)


def invert(x: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """Mirror around the centre: ``sign`` is −1 for inverted bindings, +1 otherwise."""
    return x * sign


def expo(x: np.ndarray, amount: np.ndarray) -> np.ndarray:
    """RC-style expo: ``(1−a)·x + a·x³``; soft near centre, full at the ends."""
    return (1.0 - amount) * x + amount * x * x * x


def power(x: np.ndarray, exponent: np.ndarray) -> np.ndarray:
    """``sign(x)·|x|^e``: e > 1 softens the centre, e < 1 sharpens it."""
    return np.copysign(np.abs(x) ** exponent, x)


def scale(x: np.ndarray, out_min: np.ndarray, out_max: np.ndarray) -> np.ndarray:
    """−1..1 → output range (−1 → out_min, +1 → out_max)."""
    return out_min + (x + 1.0) * 0.5 * (out_max - out_min)


def rate(
    position: np.ndarray,
    x: np.ndarray,
    speed: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    dt: float,
) -> None:
    """Rate mode: integrate ``x·speed`` into ``position`` (in place), bounded."""
    position += x * speed * dt
    # maximum/minimum rather than np.clip, whose Python wrapper costs several µs a call
    np.maximum(position, lo, out=position)
    np.minimum(position, hi, out=position)


def clamp(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.clip(x, lo, hi)


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Ease in/out on 0..1 (C1): used to ease a stale value to rest."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)

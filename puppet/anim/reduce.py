"""Error-bounded key reduction: samples → a few Hermite keys within a tolerance.

Each channel is fitted greedily, segment by segment: from the last key, the
next key is the farthest sample such that one cubic Hermite segment between
them — starting at the previous key's value, with its end value and both
tangents fitted by least squares — stays within the tolerance at every
sample it spans. The search grows the segment exponentially, then bisects.
A two-sample segment always fits (its end value is the sample), so the bound
holds by construction: every fit is checked on the samples, never assumed.
A channel within the tolerance of one value keeps a single key. Tangents are fitted per segment, so a key's in and out tangents
may differ (broken tangents, as glTF ``CUBICSPLINE`` and editors store them).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from puppet.anim.curves import Hermite

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Keys:
    """Reduced keys of one channel (tangents in units per second)."""

    times: Array
    values: Array
    in_tangents: Array
    out_tangents: Array

    def curve(self) -> Hermite:
        return Hermite(self.times, self.values, self.out_tangents, self.in_tangents)

    def __len__(self) -> int:
        return len(self.times)


def _fit(
    t: Array, y: Array, a: int, b: int, p0: float, tol: Array
) -> tuple[float, float, float, float]:
    """Fit the segment a..b starting at value ``p0``: (m_a, p_b, m_b, worst excess).

    The excess is the largest ``|error| - tol`` over the segment's samples: the
    fit is within the (per-sample) tolerance when it is ≤ 0.

    The end value ``p_b`` is free (least squares together with both tangents),
    so noisy samples do not pin every key to a noisy value; its error, like
    every other sample's, is inside the checked bound.
    """
    h = t[b] - t[a]
    if b - a < 2:
        slope = (y[b] - p0) / h
        return slope, float(y[b]), slope, abs(float(y[a]) - p0) - float(tol[a])
    u = (t[a : b + 1] - t[a]) / h
    u2, u3 = u * u, u * u * u
    h00 = 2 * u3 - 3 * u2 + 1
    basis = np.stack([(u3 - 2 * u2 + u) * h, -2 * u3 + 3 * u2, (u3 - u2) * h], axis=1)
    r = y[a : b + 1] - h00 * p0
    gram = basis.T @ basis
    try:
        sol = np.linalg.solve(gram, basis.T @ r)
    except np.linalg.LinAlgError:
        sol, *_ = np.linalg.lstsq(basis, r, rcond=None)
    err = float(np.max(np.abs(r - basis @ sol) - tol[a : b + 1]))
    return float(sol[0]), float(sol[1]), float(sol[2]), err


def reduce_channel(
    times: npt.ArrayLike, values: npt.ArrayLike, tolerance: float | npt.ArrayLike
) -> Keys:
    """Keys whose Hermite curve is within ``tolerance`` of every sample.

    ``tolerance`` is one bound or one per sample (tighter where a joint's
    combined error needs it). A channel that stays within the tolerance of
    one value gets one key.
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(values, dtype=float)
    n = len(t)
    if n == 0:
        raise ValueError("no samples")
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), (n,))
    if np.any(tol < 0):
        raise ValueError("tolerance must be ≥ 0")
    mid = (float(y.max()) + float(y.min())) / 2
    if n == 1 or bool(np.all(np.abs(y - mid) <= tol)):
        z = np.zeros(1)
        return Keys(t[:1].copy(), np.array([mid]), z, z.copy())
    key_t = [0]
    key_v = [float(y[0])]
    ins: list[float] = [0.0]
    outs: list[float] = []
    a = 0
    while a < n - 1:
        p0 = key_v[-1]
        best = a + 1
        best_fit = _fit(t, y, a, best, p0, tol)
        # Exponential search for a failing length, then bisect back.
        step = 2
        lo, hi = best, None
        while True:
            b = min(a + step, n - 1)
            fit = _fit(t, y, a, b, p0, tol)
            if fit[3] <= 0.0:
                lo, best, best_fit = b, b, fit
                if b == n - 1:
                    break
                step *= 2
            else:
                hi = b
                break
        if hi is not None:
            while hi - lo > 1:
                m = (lo + hi) // 2
                fit = _fit(t, y, a, m, p0, tol)
                if fit[3] <= 0.0:
                    lo, best, best_fit = m, m, fit
                else:
                    hi = m
        outs.append(best_fit[0])
        key_v.append(best_fit[1])
        ins.append(best_fit[2])
        key_t.append(best)
        a = best
    outs.append(0.0)
    return Keys(t[np.array(key_t)], np.array(key_v), np.array(ins), np.array(outs))


@dataclass(frozen=True)
class Reduction:
    """Keys per channel and how well they fit the samples."""

    keys: dict[str, Keys]
    samples: int
    max_error: float
    rms_error: float

    @property
    def n_keys(self) -> int:
        return sum(len(k) for k in self.keys.values())

    @property
    def ratio(self) -> float:
        return self.samples / max(self.n_keys, 1)


def reduce_channels(
    times: npt.ArrayLike,
    columns: dict[str, Array],
    tolerances: dict[str, float],
) -> Reduction:
    """Reduce several channels sampled at the same times; errors measured on the samples."""
    t = np.asarray(times, dtype=float)
    keys: dict[str, Keys] = {}
    worst = 0.0
    sq = 0.0
    count = 0
    for name, y in columns.items():
        k = reduce_channel(t, y, tolerances[name])
        keys[name] = k
        err = np.abs(k.curve()(t) - y)
        worst = max(worst, float(err.max()))
        sq += float(np.sum(err**2))
        count += len(y)
    rms = float(np.sqrt(sq / count)) if count else 0.0
    return Reduction(keys, count, worst, rms)

"""Error-bounded key reduction: samples → a few Hermite keys within a tolerance.

Each channel is first fitted greedily, segment by segment: from the last key,
the next key is the farthest sample such that one cubic Hermite segment
between them — starting at the previous key's value, with its end value and
both tangents fitted — stays within the tolerance at every sample it spans.
The fit is least squares relative to the tolerance, then Lawson's
reweighting towards the minimax fit (longer segments through sensor noise).
The search grows the segment exponentially, then bisects. Then the placement
is improved globally by iterative key removal: a key goes where re-fitting
the segments around it together keeps every sample within the bound.
A two-sample segment always fits (its end value is the sample), so the bound
holds by construction: every fit is checked on the samples, never assumed.
Removal is one loop for single and grouped channels; a bound object says what
tolerance a re-fit aims at and whether its errors (on the keys' curve) are kept.
A channel within the tolerance of one value keeps a single key. Tangents are
fitted per segment, so a key's in and out tangents may differ (broken
tangents, as glTF ``CUBICSPLINE`` and editors store them).

:func:`reduce_group` keys channels that share one error budget (a ball
joint's three Euler dofs against its rotation angle).
"""

from __future__ import annotations

from collections.abc import Sequence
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


LAWSON_ROUNDS = 8  # reweighting rounds that turn a least-squares fit towards minimax
REMOVAL_PASSES = 3  # passes of key removal with re-fit after the greedy placement
SHARE_ROUNDS = 4  # refits of grouped channels whose shares of the budget add up beyond it


def _solve(basis: Array, r: Array, tol: Array) -> tuple[Array, float]:
    """Coefficients fitting ``basis @ c ≈ r`` and the worst ``|error| - tol``.

    Least squares relative to the tolerance first (weights 1/tol²). Its mean
    squared relative error is a lower bound for every fit's worst relative
    error, so when it is above 1 no fit is within bounds and the search stops
    there. Otherwise Lawson's reweighting (weights grow where the relative
    error is large) moves the fit towards the minimax one, which spans longer
    segments at the same bound. The best fit found is returned, each
    candidate checked on every sample.
    """
    floor = max(1e-9 * float(np.max(tol, initial=0.0)), 1e-12)
    scale = 1.0 / np.maximum(tol, floor)
    w = scale * scale
    w = w / float(np.sum(w)) * len(w)
    best: tuple[Array, float] | None = None
    for round_ in range(LAWSON_ROUNDS + 1):
        bw = basis * w[:, None]
        try:
            sol: Array = np.asarray(np.linalg.solve(bw.T @ basis, bw.T @ r), dtype=float)
        except np.linalg.LinAlgError:
            sw = np.sqrt(w)
            fitted, *_ = np.linalg.lstsq(basis * sw[:, None], r * sw, rcond=None)
            sol = np.asarray(fitted, dtype=float)
        res = np.abs(r - basis @ sol)
        excess = float(np.max(res - tol))
        if best is None or excess < best[1]:
            best = (sol, excess)
        if excess <= 0.0:
            break
        rel = res * scale
        if round_ == 0 and float(np.mean(rel * rel)) > 1.0:
            break  # even the minimax fit overshoots somewhere
        w = w * rel
        total = float(np.sum(w))
        if not np.isfinite(total) or total <= 0:
            break
        w = w / total * len(w) + 1e-12
    assert best is not None
    return best


def _fit(
    t: Array, y: Array, a: int, b: int, p0: float, tol: Array
) -> tuple[float, float, float, float]:
    """Fit the segment a..b starting at value ``p0``: (m_a, p_b, m_b, worst excess).

    The excess is the largest ``|error| - tol`` over the segment's samples: the
    fit is within the (per-sample) tolerance when it is ≤ 0.

    The end value ``p_b`` is free (fitted together with both tangents), so
    noisy samples do not pin every key to a noisy value; its error, like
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
    sol, err = _solve(basis, r, tol[a : b + 1])
    return float(sol[0]), float(sol[1]), float(sol[2]), err


def _span_fit(
    t: Array, y: Array, knots: list[int], p: Array, tol: Array
) -> tuple[Array, Array, Array, Array]:
    """Re-fit consecutive segments between ``knots`` (sample indices) together.

    Every value between the ends and every tangent is free; an end value is
    free when it is the channel's own end, else held at ``p`` (it is shared
    with the segment beyond). ``tol`` is the bound on the span's samples.
    Returns (values, out tangents, in tangents) at the knots and the errors of
    their Hermite curve on the span's samples; a knot's in tangent at the first
    and out tangent at the last are not part of the span (returned as 0).
    """
    a, z = knots[0], knots[-1]
    n_seg = len(knots) - 1
    free = [a == 0] + [True] * (len(knots) - 2) + [z == len(t) - 1]
    col_of_value = {}
    cols = 0
    for k, f in enumerate(free):
        if f:
            col_of_value[k] = cols
            cols += 1
    tan0 = cols  # then per segment: out tangent of its start, in tangent of its end
    cols += 2 * n_seg
    rows = z - a + 1
    basis = np.zeros((rows, cols))
    r = y[a : z + 1].astype(float).copy()
    for s in range(n_seg):
        i, j = knots[s], knots[s + 1]
        h = t[j] - t[i]
        lo = i - a if s == 0 else i - a + 1  # a shared knot's sample belongs to one segment
        idx = np.arange(lo, j - a + 1)
        u = (t[idx + a] - t[i]) / h
        u2, u3 = u * u, u * u * u
        h00, h01 = 2 * u3 - 3 * u2 + 1, -2 * u3 + 3 * u2
        for k, hk in ((s, h00), (s + 1, h01)):
            if free[k]:
                basis[idx, col_of_value[k]] += hk
            else:
                r[idx] -= hk * p[k]
        basis[idx, tan0 + 2 * s] = (u3 - 2 * u2 + u) * h
        basis[idx, tan0 + 2 * s + 1] = (u3 - u2) * h
    sol, _ = _solve(basis, r, tol)
    values = np.array([sol[col_of_value[k]] if free[k] else p[k] for k in range(len(knots))])
    outs = np.zeros(len(knots))
    ins = np.zeros(len(knots))
    outs[:-1] = sol[tan0::2]
    ins[1:] = sol[tan0 + 1 :: 2]
    return values, outs, ins, Hermite(t[knots], values, outs, ins)(t[a : z + 1]) - y[a : z + 1]


@dataclass(frozen=True)
class _Tolerance:
    """What a re-fit must keep: every sample of the channel within its tolerance."""

    tolerance: Array

    def tol(self, a: int, z: int) -> Array:
        """The per-sample tolerance to re-fit samples ``a..z`` within."""
        return self.tolerance[a : z + 1]

    def accept(self, a: int, z: int, e: Array) -> bool:
        """Whether a re-fit's errors ``e`` (curve − samples on ``a..z``) are within the
        bound; accepted errors are the channel's from then on."""
        return float(np.max(np.abs(e) - self.tolerance[a : z + 1])) <= 0.0


@dataclass(frozen=True)
class _Share(_Tolerance):
    """Channel ``c`` of a group: the combined error ``|metric_i · err_i|`` within the
    tolerance at every sample, given the channels' errors ``err`` (kept up to date)."""

    metric: Array
    err: Array
    c: int

    def _others(self, a: int, z: int) -> tuple[Array, Array]:
        """The other channels' part of the combined error, and this channel's direction."""
        col = self.metric[a : z + 1, :, self.c]
        e = self.err[a : z + 1]
        return np.einsum("nij,nj->ni", self.metric[a : z + 1], e) - col * e[:, self.c, None], col

    def tol(self, a: int, z: int) -> Array:
        # What the others leave of the budget, linearised per sample as the room
        # along this channel's direction; accept() checks the re-fit exactly.
        return _room(*self._others(a, z), self.tolerance[a : z + 1])

    def accept(self, a: int, z: int, e: Array) -> bool:
        others, col = self._others(a, z)
        total = np.linalg.norm(others + col * e[:, None], axis=1)
        if float(np.max(total - self.tolerance[a : z + 1])) > 0.0:
            return False
        self.err[a : z + 1, self.c] = e
        return True


def _room(others: Array, col: Array, tol: Array) -> Array:
    """Per sample: the largest |e| with ``|others + col·e| ≤ tol`` for both signs of e.

    ``|o + c e|² = |o|² + 2 e o·c + e²|c|²``; the worse sign gives
    ``e = (sqrt((o·c)² + |c|²(tol² - |o|²)) - |o·c|) / |c|²`` (0 when out of room).
    """
    oc = np.abs(np.sum(others * col, axis=1))
    cc = np.maximum(np.sum(col * col, axis=1), 1e-300)
    disc = oc * oc + cc * (tol * tol - np.sum(others * others, axis=1))
    return np.asarray(np.maximum((np.sqrt(np.maximum(disc, 0.0)) - oc) / cc, 0.0))


def _remove_keys(
    t: Array, ys: Sequence[Array], keys: list[Keys], bounds: Sequence[_Tolerance]
) -> list[Keys]:
    """Iterative key removal with re-fit: channel ``c`` (samples ``ys[c]``) within ``bounds[c]``.

    The channels take turns, one pass each, so none of a group takes the whole
    budget first; a channel is done when a pass removes nothing.
    """
    out, live = list(keys), list(range(len(keys)))
    for _ in range(REMOVAL_PASSES):
        before = [len(k) for k in out]
        for c in live:
            out[c] = _removal_pass(t, ys[c], out[c], bounds[c])
        live = [c for c in live if len(out[c]) < before[c]]
    return out


def _removal_pass(t: Array, y: Array, keys: Keys, bound: _Tolerance) -> Keys:
    """One pass over the keys: drop a key where re-fitting its neighbourhood (two
    segments each side, merged at the key) stays within ``bound``."""
    kt: list[int] = np.searchsorted(t, keys.times).tolist()
    kv, ki, ko = keys.values.tolist(), keys.in_tangents.tolist(), keys.out_tangents.tolist()
    j = 1
    while j < len(kt) - 1:
        lo, hi = max(j - 2, 0), min(j + 2, len(kt) - 1)
        knots = kt[lo:j] + kt[j + 1 : hi + 1]
        a, z = knots[0], knots[-1]
        p = np.array(kv[lo:j] + kv[j + 1 : hi + 1])
        v, o, i_, e = _span_fit(t, y, knots, p, bound.tol(a, z))
        if bound.accept(a, z, e):
            del kt[j], kv[j], ki[j], ko[j]  # the span's keys are now lo..hi-1
            kv[lo:hi] = v.tolist()
            ko[lo : hi - 1] = o[:-1].tolist()
            ki[lo + 1 : hi] = i_[1:].tolist()
        else:
            j += 1
    return Keys(t[np.array(kt)], np.array(kv), np.array(ki), np.array(ko))


def reduce_channel(
    times: npt.ArrayLike,
    values: npt.ArrayLike,
    tolerance: float | npt.ArrayLike,
    *,
    thin: bool = True,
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
    keys = Keys(t[np.array(key_t)], np.array(key_v), np.array(ins), np.array(outs))
    return _remove_keys(t, [y], [keys], [_Tolerance(tol)])[0] if thin and len(keys) > 2 else keys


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


def reduce_group(
    times: npt.ArrayLike,
    values: npt.ArrayLike,
    tolerance: float | npt.ArrayLike,
    metric: npt.ArrayLike,
) -> list[Keys]:
    """Keys for channels ``values (n, k)`` whose combined error ``|metric_i · e_i|`` stays
    within ``tolerance`` at every sample (``metric (n, k, k)``; the identity bounds the
    Euclidean norm of the errors).

    Each channel is first reduced alone within a share of the budget, then its keys
    are thinned by removal with re-fit wherever the combined error stays in bounds:
    the channels take from the budget what the others leave, frame by frame.
    """
    t = np.asarray(times, dtype=float)
    y = np.asarray(values, dtype=float)
    mt = np.asarray(metric, dtype=float)
    n, k = y.shape
    tol = np.broadcast_to(np.asarray(tolerance, dtype=float), (n,)).copy()
    if n < 2:
        z = np.zeros(1)
        return [Keys(t[:1].copy(), y[:1, c].copy(), z, z.copy()) for c in range(k)]
    # Each channel alone within a share of the budget (tightened where the shares
    # add up beyond it), then every channel thinned against the combined error.
    share = np.repeat(tol[:, None] / np.sqrt(k), k, axis=1)
    for _ in range(SHARE_ROUNDS):
        out = [reduce_channel(t, y[:, c], share[:, c], thin=False) for c in range(k)]
        err = np.column_stack([kc.curve()(t) for kc in out]) - y
        total = np.linalg.norm(np.einsum("nij,nj->ni", mt, err), axis=1)
        bad = total > tol
        if not bad.any():
            break
        near = np.unique(np.clip(np.flatnonzero(bad)[:, None] + np.arange(-2, 3), 0, n - 1))
        share[near] *= 0.9 * np.minimum(tol[near] / np.maximum(total[near], 1e-300), 1.0)[:, None]
    else:
        # Shares that add up within the bound by the triangle inequality.
        reach = np.linalg.norm(mt, axis=1).sum(axis=1)
        even = tol / np.maximum(reach, 1e-300)
        out = [reduce_channel(t, y[:, c], even, thin=False) for c in range(k)]
    err = np.column_stack([kc.curve()(t) for kc in out]) - y
    bounds = [_Share(tol, mt, err, c) for c in range(k)]
    return _remove_keys(t, list(y.T), out, bounds)

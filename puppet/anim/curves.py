"""Function curves keyed by time, and where each is used.

* ``Step`` and ``Linear``: camera tracks' ``step`` and ``linear`` keys
  (:mod:`puppet.view.interp`).
* ``Hermite`` with Catmull-Rom tangents (:func:`catmull_rom_function`, the
  zero-parameter case of :func:`kochanek_bartels_tangents`): camera tracks'
  ``smooth`` keys; ``Hermite`` with fitted tangents: key reduction
  (:mod:`puppet.anim.reduce`, ``puppet take keys``).
* ``BetaSpline`` (bias β1, tension β2): camera tracks' ``beta`` keys.

Values may be scalars ``(n,)`` or vectors ``(n, d)``; tangents are in value units
per second, and every key has an *in* and an *out* tangent. A time-keyed curve is
also a parametric one (``domain``, ``breaks``, ``derivative``), so
:mod:`puppet.anim.arclength` reparameterises it (constant-speed camera moves).
Every ``__call__`` accepts a scalar or an array of times and returns ``(..., d)``
for vector curves, ``(...)`` for scalar ones.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np
import numpy.typing as npt

Array = npt.NDArray[np.float64]
ArrayLike = npt.ArrayLike


class ParametricCurve(Protocol):
    """A curve ``u → point`` with a derivative, as arc length needs it."""

    @property
    def domain(self) -> tuple[float, float]: ...

    @property
    def breaks(self) -> Array: ...

    def __call__(self, u: ArrayLike) -> Array: ...

    def derivative(self, u: ArrayLike) -> Array: ...


def _as_keys(times: ArrayLike, values: ArrayLike) -> tuple[Array, Array]:
    t = np.asarray(times, dtype=float)
    v = np.asarray(values, dtype=float)
    if t.ndim != 1 or len(t) < 1:
        raise ValueError("times must be a non-empty 1-D sequence")
    if len(v) != len(t):
        raise ValueError(f"{len(t)} times but {len(v)} values")
    if np.any(np.diff(t) <= 0):
        raise ValueError("key times must be strictly increasing")
    return t, v


def _locate(times: Array, t: Array) -> tuple[npt.NDArray[np.intp], Array, Array]:
    """Segment index, local parameter in [0, 1] and segment length for each ``t``.

    Times before the first key or after the last clamp to the ends (hold).
    """
    n = len(times)
    if n == 1:
        zeros = np.zeros(t.shape, dtype=np.intp)
        return zeros, np.zeros(t.shape), np.ones(t.shape)
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, n - 2)
    h = times[i + 1] - times[i]
    u = np.clip((t - times[i]) / h, 0.0, 1.0)
    return i, u, h


def _bcast(w: Array, v: Array) -> Array:
    """Reshape per-sample weights ``w`` (shape ``S``) to multiply values of shape ``S + (d…)``.

    Pads by the value dimensions only, so any shape of parameters (a 2-D grid
    of quadrature nodes, say) works with vector values.
    """
    return w.reshape(w.shape + (1,) * (v.ndim - w.ndim))


def _combine(b: Array, p0: Array, m0: Array, p1: Array, m1: Array) -> Array:
    """Σ basis·control for a Hermite segment: points p0, p1 and tangents m0, m1."""
    return (
        _bcast(b[..., 0], p0) * p0
        + _bcast(b[..., 1], p0) * m0
        + _bcast(b[..., 2], p0) * p1
        + _bcast(b[..., 3], p0) * m1
    )


class Linear:
    """Piecewise linear (the lerp): constant rate inside a segment, C0 at keys."""

    def __init__(self, times: ArrayLike, values: ArrayLike) -> None:
        self.times, self.values = _as_keys(times, values)

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.times[0]), float(self.times[-1])

    @property
    def breaks(self) -> Array:
        return self.times

    def __call__(self, t: ArrayLike) -> Array:
        ta = np.asarray(t, dtype=float)
        if len(self.times) == 1:
            return np.broadcast_to(self.values[0], ta.shape + self.values.shape[1:]).copy()
        i, u, _ = _locate(self.times, ta)
        v0, v1 = self.values[i], self.values[i + 1]
        w = _bcast(u, v0)
        return np.asarray(v0 * (1.0 - w) + v1 * w)

    def derivative(self, t: ArrayLike) -> Array:
        ta = np.asarray(t, dtype=float)
        if len(self.times) == 1:
            return np.zeros(ta.shape + self.values.shape[1:])
        i, _, h = _locate(self.times, ta)
        return np.asarray((self.values[i + 1] - self.values[i]) / _bcast(h, self.values[i]))


class Step:
    """Hold each key's value until the next key (constant interpolation)."""

    def __init__(self, times: ArrayLike, values: ArrayLike) -> None:
        self.times, self.values = _as_keys(times, values)

    def __call__(self, t: ArrayLike) -> Array:
        ta = np.asarray(t, dtype=float)
        i = np.clip(np.searchsorted(self.times, ta, side="right") - 1, 0, len(self.times) - 1)
        return np.asarray(self.values[i])


_H = np.array(  # Hermite basis: rows h00, h10, h01, h11; columns 1, u, u², u³
    [[1.0, 0.0, -3.0, 2.0], [0.0, 1.0, -2.0, 1.0], [0.0, 0.0, 3.0, -2.0], [0.0, 0.0, -1.0, 1.0]]
)


def hermite_basis(u: Array) -> Array:
    """The four cubic Hermite basis functions at ``u``: shape ``(..., 4)``."""
    powers = np.stack([np.ones_like(u), u, u * u, u * u * u], axis=-1)
    return np.asarray(powers @ _H.T)


def hermite_basis_derivative(u: Array) -> Array:
    """d/du of the Hermite basis: shape ``(..., 4)``."""
    powers = np.stack([np.zeros_like(u), np.ones_like(u), 2.0 * u, 3.0 * u * u], axis=-1)
    return np.asarray(powers @ _H.T)


class Hermite:
    """Cubic Hermite function curve with per-key in and out tangents (units/s).

    ``out_tangents[i]`` leaves key i, ``in_tangents[i]`` arrives at key i; equal
    tangents give C1 continuity, different ones a deliberate corner.
    """

    def __init__(
        self,
        times: ArrayLike,
        values: ArrayLike,
        out_tangents: ArrayLike,
        in_tangents: ArrayLike | None = None,
    ) -> None:
        self.times, self.values = _as_keys(times, values)
        self.out_tangents = np.asarray(out_tangents, dtype=float)
        self.in_tangents = (
            self.out_tangents if in_tangents is None else np.asarray(in_tangents, dtype=float)
        )
        if (
            self.out_tangents.shape != self.values.shape
            or self.in_tangents.shape != self.values.shape
        ):
            raise ValueError("tangents must have the same shape as values")

    # A time-keyed curve is also a parametric one (u = t), so ArcLength takes it
    # directly: one segment per key interval.
    @property
    def domain(self) -> tuple[float, float]:
        return float(self.times[0]), float(self.times[-1])

    @property
    def breaks(self) -> Array:
        return self.times

    def _parts(self, t: ArrayLike) -> tuple[Array, Array, Array, Array, Array, Array, Array]:
        ta = np.asarray(t, dtype=float)
        i, u, h = _locate(self.times, ta)
        if len(self.times) == 1:
            j = i
        else:
            j = i + 1
        hv = _bcast(h, self.values[i])
        return (
            u,
            hv,
            self.values[i],
            self.out_tangents[i] * hv,
            self.values[j],
            self.in_tangents[j] * hv,
            ta,
        )

    def __call__(self, t: ArrayLike) -> Array:
        u, _, p0, m0, p1, m1, ta = self._parts(t)
        out = _combine(hermite_basis(u), p0, m0, p1, m1)
        if len(self.times) > 1:
            # Hold the end values outside the keyed range.
            before = _bcast((ta < self.times[0]).astype(float), p0)
            after = _bcast((ta > self.times[-1]).astype(float), p0)
            out = out * (1 - before - after) + before * self.values[0] + after * self.values[-1]
        return np.asarray(out)

    def derivative(self, t: ArrayLike) -> Array:
        u, hv, p0, m0, p1, m1, ta = self._parts(t)
        du = _combine(hermite_basis_derivative(u), p0, m0, p1, m1)
        d = du / hv
        if len(self.times) > 1:  # the value is held outside the keys: no slope there
            held = (ta < self.times[0]) | (ta > self.times[-1])
            d = d * _bcast((~held).astype(float), p0)
        return np.asarray(d)


def kochanek_bartels_tangents(
    times: ArrayLike,
    values: ArrayLike,
    tension: float | ArrayLike = 0.0,
    continuity: float | ArrayLike = 0.0,
    bias: float | ArrayLike = 0.0,
) -> tuple[Array, Array]:
    """(in, out) tangents in units/s for Kochanek–Bartels (TCB) keys.

    Tension tightens (1) or loosens (-1) the curve at a key, continuity ≠ 0
    breaks the tangent into different in and out tangents, bias leans the
    tangent towards the previous (+1) or next (-1) segment. Non-uniform key
    spacing is handled by dividing by the two neighbouring intervals, so all
    zeros give the time-aware Catmull-Rom (central difference) tangent.
    End keys use the one neighbouring segment.
    """
    t, v = _as_keys(times, values)
    n = len(t)
    if n == 1:
        z = np.zeros_like(v)
        return z, z.copy()
    dv = np.diff(v, axis=0)
    dt = np.diff(t)
    prev_d = np.concatenate([dv[:1], dv], axis=0)  # Δ_{i-1}, with Δ_{-1} = Δ_0
    next_d = np.concatenate([dv, dv[-1:]], axis=0)  # Δ_i, with Δ_{n-1} = Δ_{n-2}
    prev_h = np.concatenate([dt[:1], dt])
    next_h = np.concatenate([dt, dt[-1:]])
    tn = np.broadcast_to(np.asarray(tension, dtype=float), (n,))
    cn = np.broadcast_to(np.asarray(continuity, dtype=float), (n,))
    bn = np.broadcast_to(np.asarray(bias, dtype=float), (n,))
    a_out = (1 - tn) * (1 + bn) * (1 + cn) / 2
    b_out = (1 - tn) * (1 - bn) * (1 - cn) / 2
    a_in = (1 - tn) * (1 + bn) * (1 - cn) / 2
    b_in = (1 - tn) * (1 - bn) * (1 + cn) / 2
    scale = 2.0 / (prev_h + next_h)  # per-segment tangents → units per second
    out = (_bcast(a_out, v) * prev_d + _bcast(b_out, v) * next_d) * _bcast(scale, v)
    inn = (_bcast(a_in, v) * prev_d + _bcast(b_in, v) * next_d) * _bcast(scale, v)
    return np.asarray(inn), np.asarray(out)


def catmull_rom_function(times: ArrayLike, values: ArrayLike) -> Hermite:
    """Time-keyed Catmull-Rom: Hermite with central-difference tangents (camera tracks'
    ``smooth``, :mod:`puppet.view.interp`)."""
    inn, out = kochanek_bartels_tangents(times, values)
    return Hermite(times, values, out, inn)


def beta_basis_matrix(bias: float = 1.0, tension: float = 0.0) -> Array:
    """Barsky's uniform cubic Beta-spline basis: rows b₋₂, b₋₁, b₀, b₁; columns 1, u, u², u³.

    ``bias`` (β1 > 0) skews each segment towards one side — the right-hand
    derivative at a join is β1 times the left-hand one (G1, not C1) — and
    ``tension`` (β2 ≥ 0) pulls the curve towards its control polygon, adding
    β2 times the tangent to the second derivative at each join (G2). β1 = 1,
    β2 = 0 is the uniform cubic B-spline.
    """
    b1, b2 = float(bias), float(tension)
    if not b1 > 0.0 or not b2 >= 0.0:
        raise ValueError(f"a Beta-spline needs bias > 0 and tension >= 0, not {b1}, {b2}")
    d = 2 * b1**3 + 4 * b1**2 + 4 * b1 + b2 + 2
    m = np.array(
        [
            [2 * b1**3, -6 * b1**3, 6 * b1**3, -2 * b1**3],
            [
                4 * b1**2 + 4 * b1 + b2,
                6 * b1**3 - 6 * b1,
                -6 * b1**3 - 6 * b1**2 - 3 * b2,
                2 * b1**3 + 2 * b1**2 + 2 * b1 + 2 * b2,
            ],
            [2, 6 * b1, 6 * b1**2 + 3 * b2, -2 * b1**2 - 2 * b1 - 2 * b2 - 2],
            [0, 0, 0, 2],
        ]
    )
    return np.asarray(m / d)


class BetaSpline:
    """A time-keyed uniform cubic Beta-spline: the keys are its control points.

    Like a B-spline it approximates: it starts on the first key and ends on the
    last (end keys tripled) and passes near the others, automatically G2 at
    every join whatever the keys. Key ``i`` has most pull at the join after
    segment ``i``; time maps linearly onto the segments between those joins,
    so the curve reaches each key's neighbourhood at the key's time.
    """

    def __init__(
        self, times: ArrayLike, values: ArrayLike, bias: float = 1.0, tension: float = 0.0
    ) -> None:
        self.times, self.values = _as_keys(times, values)
        self.bias, self.tension = float(bias), float(tension)
        self.basis = beta_basis_matrix(bias, tension)
        n = len(self.times)
        v = self.values
        self.control = np.concatenate([v[:1], v[:1], v, v[-1:], v[-1:]], axis=0)
        # key time → spline parameter s (segment index + u): the ends at 0 and n + 1
        self._s_at = np.array([0.0, *range(2, n), n + 1.0]) if n > 1 else np.zeros(1)
        self.segments = n + 1

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.times[0]), float(self.times[-1])

    @property
    def breaks(self) -> Array:
        """The times of the segment joins (where a derivative may turn)."""
        if len(self.times) == 1:
            return self.times
        return np.asarray(np.interp(np.arange(self.segments + 1.0), self._s_at, self.times))

    def _param(self, t: ArrayLike) -> tuple[Array, npt.NDArray[np.intp], Array, Array]:
        ta = np.asarray(t, dtype=float)
        if len(self.times) == 1:
            z = np.zeros(ta.shape)
            return z, np.zeros(ta.shape, dtype=np.intp), z, z
        s = np.interp(ta, self.times, self._s_at)
        seg = np.clip(np.floor(s).astype(np.intp), 0, self.segments - 1)
        u = s - seg
        # ds/dt on the piece of the time map that holds t (0 outside the keys: held)
        k = np.clip(np.searchsorted(self.times, ta, side="right") - 1, 0, len(self.times) - 2)
        rate = np.diff(self._s_at)[k] / np.diff(self.times)[k]
        rate = np.where((ta < self.times[0]) | (ta > self.times[-1]), 0.0, rate)
        return s, seg, u, rate

    def _eval(self, seg: npt.NDArray[np.intp], u: Array, powers: Array) -> Array:
        w = powers @ self.basis.T  # (..., 4) weights of the segment's control points
        c = self.control
        out = _bcast(w[..., 0], c[seg]) * c[seg]
        for k in range(1, 4):
            out = out + _bcast(w[..., k], c[seg]) * c[seg + k]
        return np.asarray(out)

    def __call__(self, t: ArrayLike) -> Array:
        if len(self.times) == 1:
            ta = np.asarray(t, dtype=float)
            return np.broadcast_to(self.values[0], ta.shape + self.values.shape[1:]).copy()
        _, seg, u, _ = self._param(t)
        return self._eval(seg, u, np.stack([np.ones_like(u), u, u * u, u**3], axis=-1))

    def derivative(self, t: ArrayLike) -> Array:
        """d/dt (value units per second)."""
        _, seg, u, rate = self._param(t)
        if len(self.times) == 1:
            return np.zeros(u.shape + self.values.shape[1:])
        d = self._eval(seg, u, np.stack([np.zeros_like(u), np.ones_like(u), 2 * u, 3 * u * u], -1))
        return np.asarray(d * _bcast(rate, d))

    def segment(self, j: int, u: ArrayLike, order: int = 0) -> Array:
        """Segment ``j``'s point (or its ``order``-th derivative in ``u``) at ``u`` ∈ [0, 1]."""
        ua = np.asarray(u, dtype=float)
        one, zero = np.ones_like(ua), np.zeros_like(ua)
        powers = [
            [one, ua, ua * ua, ua**3],
            [zero, one, 2 * ua, 3 * ua * ua],
            [zero, zero, 2 * one, 6 * ua],
        ][order]
        seg = np.full(ua.shape, j, dtype=np.intp)
        return self._eval(seg, ua, np.stack(powers, axis=-1))

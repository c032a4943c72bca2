"""Vectorised smoothing filters; each holds its state for a subset of bindings.

* One Euro (Casiez, Roussel, Vogel, CHI 2012): an adaptive low-pass whose
  cutoff rises with speed: little lag when moving, little jitter when still.
* EMA: exponential moving average with a fixed weight per tick.
* Slew: a rate limit, units per second.
* Spring: a critically damped spring (no overshoot) with a natural frequency,
  stepped exactly, so it is stable at any tick length.
"""

from __future__ import annotations

import math

import numpy as np


def _alpha(cutoff: np.ndarray, dt: float) -> np.ndarray:
    tau = 1.0 / (2.0 * math.pi * cutoff)
    return 1.0 / (1.0 + tau / dt)


def _contiguous(idx: np.ndarray) -> slice | None:
    """``idx`` as a slice when it is a run of consecutive indices (views, no gather)."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return None


class Filter:
    """Base: ``idx`` selects the bindings this filter owns.

    A first-order filter moves ``y`` by a shaped fraction of ``x − y`` each tick
    (:meth:`_shape`); others override :meth:`_step`.
    """

    first_order = True

    def __init__(self, idx: np.ndarray) -> None:
        self.idx = idx
        self._slice = _contiguous(idx)
        self.y = np.zeros(len(idx))
        self._diff = np.zeros(len(idx))  # scratch, reused every tick
        self.primed = False

    def reset(self, values: np.ndarray) -> None:
        """Jump the state to ``values`` (full-length array), e.g. after a stale ease."""
        self.y[:] = values[self.idx]
        self._reset_extra()

    def _reset_extra(self) -> None:
        pass

    def apply(self, x: np.ndarray, dt: float) -> None:
        """Filter ``x[idx]`` in place."""
        sl = self._slice
        xs = x[sl] if sl is not None else x[self.idx]
        if not self.primed:
            self.y[:] = xs
            self._reset_extra()
            self.primed = True
        else:
            self._step(xs, dt)
        if sl is not None:
            x[sl] = self.y
        else:
            x[self.idx] = self.y

    def _step(self, xs: np.ndarray, dt: float) -> None:
        diff = np.subtract(xs, self.y, out=self._diff)
        self._shape(diff, dt)
        self.y += diff

    def _shape(self, diff: np.ndarray, dt: float) -> None:  # pragma: no cover - abstract
        """First-order filters: turn ``diff = x − y`` (in place) into this tick's step of ``y``."""
        raise NotImplementedError

    def _share(self, y: np.ndarray, diff: np.ndarray) -> None:
        """Keep the state in views of a :class:`FilterBank`'s arrays."""
        y[:] = self.y
        self.y, self._diff = y, diff


# The steps below write into preallocated arrays (``out=``): at tens of
# bindings a numpy call costs more than its arithmetic, so fewer calls and no
# temporaries is what makes them fast.


class OneEuro(Filter):
    def __init__(
        self, idx: np.ndarray, min_cutoff: np.ndarray, beta: np.ndarray, d_cutoff: np.ndarray
    ) -> None:
        super().__init__(idx)
        self.min_cutoff = min_cutoff
        self.beta = beta
        self.d_cutoff = d_cutoff
        self.dx = np.zeros(len(idx))
        with np.errstate(divide="ignore"):  # a zero cutoff: τ = ∞ (the derivative holds)
            self._tau_d = 1.0 / (2.0 * math.pi * d_cutoff)
        # 2π·cutoff = 2π·min_cutoff + 2π·β·|dx|, scaled once here
        self._w_min = 2.0 * math.pi * min_cutoff
        self._w_beta = 2.0 * math.pi * beta
        self._finite_tau = bool(np.isfinite(self._tau_d).all())
        self._a = np.zeros(len(idx))
        self._b = np.zeros(len(idx))

    def _reset_extra(self) -> None:
        self.dx[:] = 0.0

    def _shape(self, diff: np.ndarray, dt: float) -> None:
        # The textbook steps, rearranged into fewer numpy calls (each costs more
        # than its arithmetic at these sizes), equal to rounding:
        #   dx += α_d·(diff/dt − dx), α_d = dt / (dt + τ_d)  ⇔  dx = (τ_d·dx + diff) / (dt + τ_d)
        #   α = u / (1 + u), u = 2π·cutoff·dt                ⇔  α = w / (w + 1/dt), w = 2π·cutoff
        a, b, dx = self._a, self._b, self.dx
        np.add(self._tau_d, dt, out=a)
        if self._finite_tau:
            dx *= self._tau_d
            dx += diff
            dx /= a
        else:  # τ_d = ∞ would make ∞/∞ above; this form leaves dx as it is there
            np.multiply(dx, dt, out=b)
            np.subtract(diff, b, out=b)
            b /= a
            dx += b
        np.abs(dx, out=a)
        a *= self._w_beta
        a += self._w_min
        np.add(a, 1.0 / dt, out=b)
        a /= b
        diff *= a


class Ema(Filter):
    def __init__(self, idx: np.ndarray, alpha: np.ndarray) -> None:
        super().__init__(idx)
        self.alpha = alpha

    def _shape(self, diff: np.ndarray, dt: float) -> None:
        diff *= self.alpha


class Slew(Filter):
    def __init__(self, idx: np.ndarray, max_rate: np.ndarray) -> None:
        super().__init__(idx)
        self.max_rate = max_rate
        self._step_hi = np.zeros(len(idx))
        self._step_lo = np.zeros(len(idx))

    def _shape(self, diff: np.ndarray, dt: float) -> None:
        hi, lo = self._step_hi, self._step_lo
        np.multiply(self.max_rate, dt, out=hi)
        np.negative(hi, out=lo)
        np.minimum(diff, hi, out=diff)
        np.maximum(diff, lo, out=diff)


class Spring(Filter):
    first_order = False

    def __init__(self, idx: np.ndarray, frequency: np.ndarray) -> None:
        super().__init__(idx)
        self.omega = 2.0 * math.pi * frequency
        self.v = np.zeros(len(idx))
        self._e = np.zeros(len(idx))
        self._k = np.zeros(len(idx))

    def _reset_extra(self) -> None:
        self.v[:] = 0.0

    def _step(self, xs: np.ndarray, dt: float) -> None:
        # Exact step of x'' = ω²(target − x) − 2ω x' (critical damping):
        # d = x − target, k = v + ω·d, x' = target + (d + k·dt)·e, v' = (v − ω·k·dt)·e, e = exp(−ω·dt)
        w, d, k, e = self.omega, self._diff, self._k, self._e
        np.multiply(w, -dt, out=e)
        np.exp(e, out=e)
        np.subtract(self.y, xs, out=d)
        np.multiply(w, d, out=k)
        k += self.v
        k *= dt  # k·dt from here on
        np.add(d, k, out=self.y)
        self.y *= e
        self.y += xs
        k *= w
        self.v -= k
        self.v *= e


class FilterBank:
    """Filters over disjoint bindings, applied together.

    First-order filters whose bindings form one contiguous run share their
    state arrays, so ``x − y``, the update of ``y`` and the write-back are one
    call each for all of them instead of one per filter.
    """

    def __init__(self, filters: list[Filter]) -> None:
        self.filters = filters
        runs = [f for f in filters if f.first_order and f._slice is not None]
        runs.sort(key=lambda f: f._slice.start)  # type: ignore[union-attr]
        start = runs[0]._slice.start if runs else 0  # type: ignore[union-attr]
        stop = start
        shared: list[Filter] = []
        for f in runs:
            sl = f._slice
            assert sl is not None
            if sl.start != stop:
                break
            shared.append(f)
            stop = sl.stop
        self.shared = shared
        self.others = [f for f in filters if f not in shared]
        self._range = slice(start, stop)
        self.y = np.zeros(stop - start)
        self._diff = np.zeros(stop - start)
        self._views: list[tuple[Filter, slice]] = []
        for f in shared:
            sl = f._slice
            assert sl is not None
            local = slice(sl.start - start, sl.stop - start)
            f._share(self.y[local], self._diff[local])
            self._views.append((f, local))
        self.primed = False

    def apply(self, x: np.ndarray, dt: float) -> None:
        """Filter every owned binding of ``x`` in place."""
        if self._views:
            xs = x[self._range]
            if not self.primed:
                self.y[:] = xs
                for f, _ in self._views:
                    f._reset_extra()
                    f.primed = True
                self.primed = True
            else:
                diff = np.subtract(xs, self.y, out=self._diff)
                for f, local in self._views:
                    f._shape(diff[local], dt)
                self.y += diff
                xs[...] = self.y
        for f in self.others:
            f.apply(x, dt)

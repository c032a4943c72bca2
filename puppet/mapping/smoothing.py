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


class Filter:
    """Base: ``idx`` selects the bindings this filter owns."""

    def __init__(self, idx: np.ndarray) -> None:
        self.idx = idx
        self.y = np.zeros(len(idx))
        self.primed = False

    def reset(self, values: np.ndarray) -> None:
        """Jump the state to ``values`` (full-length array), e.g. after a stale ease."""
        self.y[:] = values[self.idx]
        self._reset_extra()

    def _reset_extra(self) -> None:
        pass

    def apply(self, x: np.ndarray, dt: float) -> None:
        """Filter ``x[idx]`` in place."""
        xs = x[self.idx]
        if not self.primed:
            self.y[:] = xs
            self._reset_extra()
            self.primed = True
        else:
            self._step(xs, dt)
        x[self.idx] = self.y

    def _step(self, xs: np.ndarray, dt: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


class OneEuro(Filter):
    def __init__(
        self, idx: np.ndarray, min_cutoff: np.ndarray, beta: np.ndarray, d_cutoff: np.ndarray
    ) -> None:
        super().__init__(idx)
        self.min_cutoff = min_cutoff
        self.beta = beta
        self.d_cutoff = d_cutoff
        self.dx = np.zeros(len(idx))

    def _reset_extra(self) -> None:
        self.dx[:] = 0.0

    def _step(self, xs: np.ndarray, dt: float) -> None:
        dx = (xs - self.y) / dt
        self.dx += _alpha(self.d_cutoff, dt) * (dx - self.dx)
        cutoff = self.min_cutoff + self.beta * np.abs(self.dx)
        self.y += _alpha(cutoff, dt) * (xs - self.y)


class Ema(Filter):
    def __init__(self, idx: np.ndarray, alpha: np.ndarray) -> None:
        super().__init__(idx)
        self.alpha = alpha

    def _step(self, xs: np.ndarray, dt: float) -> None:
        self.y += self.alpha * (xs - self.y)


class Slew(Filter):
    def __init__(self, idx: np.ndarray, max_rate: np.ndarray) -> None:
        super().__init__(idx)
        self.max_rate = max_rate

    def _step(self, xs: np.ndarray, dt: float) -> None:
        step = self.max_rate * dt
        self.y += np.clip(xs - self.y, -step, step)


class Spring(Filter):
    def __init__(self, idx: np.ndarray, frequency: np.ndarray) -> None:
        super().__init__(idx)
        self.omega = 2.0 * math.pi * frequency
        self.v = np.zeros(len(idx))

    def _reset_extra(self) -> None:
        self.v[:] = 0.0

    def _step(self, xs: np.ndarray, dt: float) -> None:
        # Exact step of x'' = ω²(target − x) − 2ω x' (critical damping).
        w = self.omega
        d = self.y - xs
        k = self.v + w * d
        e = np.exp(-w * dt)
        self.y = xs + (d + k * dt) * e
        self.v = (self.v - w * k * dt) * e

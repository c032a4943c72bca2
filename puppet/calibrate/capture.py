"""What a capture measured: the rest (centre, noise) and the sweep (min, max, speed).

Pure functions of the samples; the flow collects them from the devices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


class CaptureError(ValueError):
    """A capture that cannot be used; the message says what to do instead."""


@dataclass(frozen=True)
class Rest:
    """A control left alone: where it sits and how much it jitters."""

    centre: float  # median
    noise: float  # standard deviation
    peak: float  # largest distance from the centre
    n: int
    rate_hz: float  # samples per second while resting


@dataclass(frozen=True)
class Sweep:
    """A control moved through its range."""

    minimum: float
    maximum: float
    speed: float  # 90th percentile of |dx/dt|, channel units per second
    n: int

    @property
    def span(self) -> float:
        return self.maximum - self.minimum


def rest_stats(values: Sequence[float], duration_s: float) -> Rest:
    """Centre and jitter of samples taken while the control was left alone."""
    x = _finite(values)
    if len(x) < 3:
        raise CaptureError(f"only {len(x)} samples while resting: is the device sending?")
    centre = float(np.median(x))
    return Rest(
        centre=centre,
        noise=float(np.std(x)),
        peak=float(np.max(np.abs(x - centre))),
        n=len(x),
        rate_hz=len(x) / duration_s if duration_s > 0 else 0.0,
    )


def sweep_stats(values: Sequence[float], times: Sequence[float]) -> Sweep:
    """Range and typical speed of samples taken while the control was moved."""
    x = _finite(values)
    if len(x) < 3:
        raise CaptureError(f"only {len(x)} samples while moving: is the device sending?")
    t = np.asarray(times, dtype=float)[np.isfinite(np.asarray(values, dtype=float))]
    speed = 0.0
    if len(t) >= 3:
        dt = np.diff(t)
        ok = dt > 0
        if ok.any():
            v = np.abs(np.diff(x)[ok] / dt[ok])
            speed = float(np.percentile(v, 90))
    return Sweep(float(np.min(x)), float(np.max(x)), speed, len(x))


def check_moved(rest: Rest, sweep: Sweep, nominal_span: float | None = None) -> None:
    """Raise :class:`CaptureError` when the sweep is indistinguishable from resting.

    It must exceed the rest jitter clearly, and a tenth of the channel's nominal
    range when that is known (a stick that moved a hair was not swept)."""
    need = max(8.0 * rest.noise, 2.0 * rest.peak, 1e-9)
    if nominal_span is not None and math.isfinite(nominal_span) and nominal_span > 0:
        need = max(need, 0.1 * nominal_span)
    if sweep.span <= need:
        raise CaptureError(
            f"the channel never moved (range {sweep.span:.4g}, need more than {need:.4g}): "
            "is it the right channel? move it through its whole range"
        )


def check_centre(rest: Rest, sweep: Sweep) -> None:
    """The rest must lie inside the swept range (within its jitter)."""
    slack = 3.0 * rest.noise + 1e-9
    if not sweep.minimum - slack <= rest.centre <= sweep.maximum + slack:
        raise CaptureError(
            f"centre {rest.centre:.4g} is outside the swept range "
            f"[{sweep.minimum:.4g}, {sweep.maximum:.4g}]: let go at the start, "
            "then move through the whole range"
        )


def _finite(values: Sequence[float]) -> np.ndarray:
    x = np.asarray(values, dtype=float)
    return x[np.isfinite(x)]

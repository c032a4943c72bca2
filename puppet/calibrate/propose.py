"""Proposals from captures: a binding's calibrate/deadband/smoothing, a waldo joint's zero/direction.

Pure functions; numbers are rounded so the written config stays readable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from puppet.calibrate.capture import CaptureError, Rest, Sweep

# The share of the span taken in at each end, so the full output is reachable
# without straining the stick against its stop.
END_MARGIN = 0.02
# A rest this close to an end (share of the span) is one-sided: a trigger, a pedal.
ONE_SIDED = 0.08
MIN_DEADBAND = 0.02  # sticks drift between let-gos more than one rest shows
MAX_DEADBAND = 0.25
# One Euro: jitter left after filtering at rest, as a share of the input span.
RESIDUAL_JITTER = 0.001
MIN_CUTOFF_HZ = (0.5, 10.0)
FAST_CUTOFF_HZ = 10.0  # the cutoff reached at the sweep's typical fast speed
MAX_BETA = 100.0
GEAR_TOLERANCE = 0.25  # a person's "right angle" is not exact


@dataclass(frozen=True)
class RangeProposal:
    in_min: float
    in_max: float
    center: float | None  # None: one-sided (rest at an end), the midpoint is the centre
    out_min: float
    out_max: float
    deadband: float
    min_cutoff: float
    beta: float

    def calibrate_table(self) -> dict[str, float]:
        t = {"in_min": self.in_min, "in_max": self.in_max}
        if self.center is not None:
            t["center"] = self.center
        t.update(out_min=self.out_min, out_max=self.out_max)
        return t

    def smoothing_table(self) -> dict[str, float | str]:
        return {"kind": "one_euro", "min_cutoff": self.min_cutoff, "beta": self.beta}


def round_sig(x: float, digits: int = 4) -> float:
    """``x`` to ``digits`` significant digits (0 stays 0)."""
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, digits - 1 - math.floor(math.log10(abs(x))))


def propose_range(
    rest: Rest,
    sweep: Sweep,
    out_range: tuple[float, float],
    *,
    descending: bool = False,
    loop_hz: float = 250.0,
) -> RangeProposal:
    """Calibrate, deadband and One Euro smoothing for a captured control.

    ``out_range`` is (out_min, out_max) to keep; ``descending`` keeps a
    reversed input range (in_min > in_max) the binding had."""
    span = sweep.span
    if not span > 0:
        raise CaptureError("the channel never moved")
    margin = max(END_MARGIN * span, 2.0 * rest.noise)
    lo, hi = sweep.minimum + margin, sweep.maximum - margin
    if not lo < hi:
        lo, hi = sweep.minimum, sweep.maximum
    out_min, out_max = out_range
    one_sided = min(rest.centre - sweep.minimum, sweep.maximum - rest.centre) < ONE_SIDED * span
    if one_sided:
        # the rest end maps to out_min: a released trigger closes the jaw
        # the rest itself (past its jitter) is the rest end: released reads exactly out_min
        near_top = sweep.maximum - rest.centre < rest.centre - sweep.minimum
        jitter = 2.0 * rest.noise
        if near_top:
            in_min, in_max = min(rest.centre - jitter, hi), lo
        else:
            in_min, in_max = max(rest.centre + jitter, lo), hi
        center = None
        deadband = 0.0  # a deadband sits around the midpoint: it would cut a trigger's middle
        half_in = abs(in_max - in_min) / 2
    else:
        centre = min(max(rest.centre, lo + 1e-9 * span), hi - 1e-9 * span)
        in_min, in_max = (hi, lo) if descending else (lo, hi)
        center = centre
        half_in = min(centre - lo, hi - centre)
        jitter = max(rest.peak, 4.0 * rest.noise)
        deadband = min(MAX_DEADBAND, max(MIN_DEADBAND, 1.5 * jitter / half_in))
        deadband = math.ceil(deadband * 200) / 200  # up to the next 0.005
    min_cutoff, beta = propose_one_euro(
        rest.noise, sweep.speed, span, abs(out_max - out_min) / 2 / half_in, loop_hz
    )
    digits = _digits(span)
    return RangeProposal(
        in_min=round(in_min, digits),
        in_max=round(in_max, digits),
        center=None if center is None else round(center, digits),
        out_min=out_min,
        out_max=out_max,
        deadband=deadband,
        min_cutoff=min_cutoff,
        beta=beta,
    )


def propose_one_euro(
    noise: float, speed: float, span: float, gain: float, loop_hz: float
) -> tuple[float, float]:
    """(min_cutoff Hz, beta) for a One Euro filter running at ``loop_hz``.

    At rest the filter is a first-order low-pass; its output jitter is
    ``noise · sqrt(α / (2 − α))``. ``min_cutoff`` is the highest cutoff that
    brings that under ``RESIDUAL_JITTER`` of the span (bounded); ``beta`` opens
    the cutoff to ``FAST_CUTOFF_HZ`` at the sweep's typical fast speed, in the
    binding's output units (``gain`` per input unit), so fast moves do not lag."""
    lo, hi = MIN_CUTOFF_HZ
    target = RESIDUAL_JITTER * span
    if noise <= target:
        fc = hi
    else:
        r2 = (target / noise) ** 2
        alpha = 2 * r2 / (1 + r2)
        fc = alpha / (1 - alpha) * loop_hz / (2 * math.pi)
        fc = min(hi, max(lo, fc))
    fc = round_sig(fc, 2)
    v = speed * gain
    # a sweep too slow to measure leaves beta off rather than at infinity
    beta = 0.0 if not v > 1e-6 else min(MAX_BETA, max(0.0, (FAST_CUTOFF_HZ - fc) / v))
    return fc, round_sig(beta, 2)


def _digits(span: float) -> int:
    """Decimals that keep about four significant digits of the span."""
    return max(0, 3 - math.floor(math.log10(span))) if span > 0 else 6


# -- waldo joints ------------------------------------------------------------------------


@dataclass(frozen=True)
class JointProposal:
    zero: int
    direction: int
    measured_ratio: float | None  # servo turn per joint turn in the second pose
    warning: str = ""


def propose_zero(ticks: list[float]) -> int:
    """The servo's ticks in the rest pose (median of the capture)."""
    finite = sorted(t for t in ticks if math.isfinite(t))
    if not finite:
        raise CaptureError("no position read in the rest pose")
    n = len(finite)
    mid = finite[n // 2] if n % 2 else (finite[n // 2 - 1] + finite[n // 2]) / 2
    return round(mid)


def propose_direction(
    servo_delta_rad: float,
    joint_delta_rad: float,
    gear_ratio: float,
    *,
    min_servo_rad: float = math.radians(5.0),
) -> tuple[int, float, str]:
    """(direction, measured gear ratio, warning) from one gesture.

    ``servo_delta_rad``: how far the servo turned; ``joint_delta_rad``: how far
    the gesture turns the joint (signed, the character's convention). A servo
    that turned less than ``min_servo_rad`` did not take part: CaptureError."""
    if not abs(servo_delta_rad) >= min_servo_rad:
        raise CaptureError(
            f"the servo turned only {math.degrees(abs(servo_delta_rad)):.1f}° "
            "(is it the joint that moves in this pose?)"
        )
    if joint_delta_rad == 0:
        raise CaptureError("the pose does not move this joint")
    direction = 1 if (servo_delta_rad > 0) == (joint_delta_rad > 0) else -1
    measured = abs(servo_delta_rad / joint_delta_rad)
    warning = ""
    expected = abs(gear_ratio)
    if abs(measured / expected - 1) > GEAR_TOLERANCE:
        warning = (
            f"measured gear ratio {measured:.2f} (servo turns per joint turn), "
            f"config says {gear_ratio:g}: check gear_ratio"
        )
    return direction, round_sig(measured, 3), warning

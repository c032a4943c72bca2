"""Capture statistics and proposals: properties over random captures."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from puppet.calibrate.capture import (
    CaptureError,
    Rest,
    Sweep,
    check_centre,
    check_moved,
    rest_stats,
    sweep_stats,
)
from puppet.calibrate.propose import (
    MIN_CUTOFF_HZ,
    propose_direction,
    propose_one_euro,
    propose_range,
    propose_zero,
    round_sig,
)
from puppet.config.model import BindingConfig, CalibrateConfig
from puppet.mapping.bindings import Mapping

finite = st.floats(-1e4, 1e4, allow_nan=False)


@st.composite
def captures(draw: st.DrawFn) -> tuple[Rest, Sweep]:
    lo = draw(st.floats(-1000, 1000))
    span = draw(st.floats(1e-3, 2000))
    hi = lo + span
    centre = draw(st.floats(lo, hi))
    noise = draw(st.floats(0, span / 50))
    peak = draw(st.floats(noise, max(noise, span / 20)))
    speed = draw(st.floats(0, 100 * span))
    return Rest(centre, noise, peak, 100, 100.0), Sweep(lo, hi, speed, 200)


@given(st.lists(finite, min_size=3, max_size=200))
def test_rest_stats_bound_the_samples(values: list[float]) -> None:
    r = rest_stats(values, 1.0)
    assert min(values) <= r.centre <= max(values)
    assert r.noise >= 0 and r.peak >= 0
    # the RMS spread around the mean is at most the largest distance from the median
    assert r.peak >= r.noise - 1e-9 * max(1.0, abs(r.centre))


@given(st.lists(finite, min_size=3, max_size=200))
def test_sweep_stats_range_is_the_extremes(values: list[float]) -> None:
    s = sweep_stats(values, [k * 0.01 for k in range(len(values))])
    assert (s.minimum, s.maximum) == (min(values), max(values))
    assert s.speed >= 0 and math.isfinite(s.speed)


def test_too_few_samples_is_a_capture_error() -> None:
    with pytest.raises(CaptureError, match="is the device sending"):
        rest_stats([0.0, math.nan], 1.0)


@given(captures(), st.tuples(finite, finite), st.booleans())
@settings(max_examples=300)
def test_proposal_is_a_valid_calibration_that_maps_the_range(
    cap: tuple[Rest, Sweep], out: tuple[float, float], descending: bool
) -> None:
    rest, sweep = cap
    assume(out[0] != out[1])
    p = propose_range(rest, sweep, out, descending=descending)
    cal = CalibrateConfig(p.in_min, p.in_max, p.center, p.out_min, p.out_max)
    assert sweep.minimum <= min(p.in_min, p.in_max) < max(p.in_min, p.in_max) <= sweep.maximum
    if p.center is not None:
        assert min(p.in_min, p.in_max) < p.center < max(p.in_min, p.in_max)
    assert 0.0 <= p.deadband <= 0.25
    assert MIN_CUTOFF_HZ[0] * 0.95 <= p.min_cutoff <= MIN_CUTOFF_HZ[1] and p.beta >= 0
    assert (p.out_min, p.out_max) == out
    # through the real mapping: the rest maps to the middle (or out_min, one-sided),
    # the ends to the output's ends
    b = BindingConfig(target="t", channel="c", calibrate=cal, deadband=p.deadband)
    m = Mapping([b], lambda ch: 0, [0.0], [False])

    def f(x: float) -> float:
        m.step(np.array([x]), np.ones(1, dtype=bool), 0.0, 0.01)
        return float(m.out[0])

    tol = 1e-6 * max(1.0, abs(out[0]), abs(out[1]))
    assert f(p.in_min) == pytest.approx(out[0], abs=tol, rel=1e-6)
    assert f(p.in_max) == pytest.approx(out[1], abs=tol, rel=1e-6)
    if p.center is not None:
        assert f(p.center) == pytest.approx((out[0] + out[1]) / 2, abs=tol, rel=1e-6)
    else:
        assert f(rest.centre) == pytest.approx(out[0], abs=tol + 0.05 * abs(out[1] - out[0]))


@given(
    st.floats(0, 1), st.floats(0, 1), st.floats(0, 100), st.floats(1e-3, 1e3), st.floats(10, 2000)
)
def test_one_euro_less_jitter_means_no_lower_cutoff(
    n1: float, n2: float, speed: float, gain: float, hz: float
) -> None:
    quiet, noisy = sorted((n1, n2))
    fq, bq = propose_one_euro(quiet, speed, 2.0, gain, hz)
    fn, bn = propose_one_euro(noisy, speed, 2.0, gain, hz)
    assert fq >= fn
    for f, b in ((fq, bq), (fn, bn)):
        assert MIN_CUTOFF_HZ[0] <= f <= MIN_CUTOFF_HZ[1] and b >= 0 and math.isfinite(b)


@given(captures())
def test_checks_accept_a_good_capture(cap: tuple[Rest, Sweep]) -> None:
    rest, sweep = cap
    assume(sweep.span > max(8 * rest.noise, 2 * rest.peak))
    check_moved(rest, sweep)
    check_centre(rest, sweep)


@given(captures(), st.floats(0.01, 10))
def test_centre_outside_the_range_is_refused(cap: tuple[Rest, Sweep], by: float) -> None:
    rest, sweep = cap
    outside = Rest(sweep.maximum + 3 * rest.noise + by * sweep.span, *list(vars(rest).values())[1:])
    with pytest.raises(CaptureError, match="outside the swept range"):
        check_centre(outside, sweep)


def test_a_still_channel_never_moved() -> None:
    rest = Rest(0.0, 0.01, 0.03, 100, 100)
    with pytest.raises(CaptureError, match="never moved"):
        check_moved(rest, Sweep(-0.02, 0.03, 0.1, 100))
    with pytest.raises(CaptureError, match="never moved"):  # a hair of a 2-wide stick
        check_moved(Rest(0, 0, 0, 100, 100), Sweep(-0.05, 0.05, 1, 100), nominal_span=2.0)


@given(st.floats(-math.pi, math.pi), st.sampled_from([-1.0, 1.0]), st.floats(0.2, 5))
def test_direction_and_ratio_recover_the_mounting(q: float, sign: float, gear: float) -> None:
    servo = sign * gear * q
    assume(abs(servo) >= math.radians(5.0))  # a servo that turned less took no part
    direction, ratio, warning = propose_direction(servo, q, gear)
    assert direction == sign
    assert ratio == pytest.approx(gear, rel=5e-3)  # three significant digits
    assert warning == ""
    _, _, warning = propose_direction(servo, q, gear * 2)
    assert "gear ratio" in warning


def test_a_servo_that_did_not_turn_is_a_capture_error() -> None:
    with pytest.raises(CaptureError, match="turned only"):
        propose_direction(0.01, math.pi / 2, 1.0)


@given(st.lists(st.floats(0, 4095), min_size=1, max_size=50))
def test_zero_is_the_median_tick(ticks: list[float]) -> None:
    z = propose_zero(ticks)
    assert min(ticks) - 1 <= z <= max(ticks) + 1
    assert isinstance(z, int)


@given(st.floats(-1e9, 1e9), st.integers(1, 8))
def test_round_sig_is_close(x: float, digits: int) -> None:
    assert round_sig(x, digits) == pytest.approx(x, rel=10 ** (1 - digits), abs=1e-300)

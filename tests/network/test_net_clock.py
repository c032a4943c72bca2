"""The clock estimate: min-RTT filtering bounds the error by the least-delayed ping."""

from __future__ import annotations

import random

from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.network.clock import ClockEstimator


def _simulate(
    est: ClockEstimator, offset: float, drift: float, seed: int, n: int, period: float
) -> float:
    """Pings against a station clock ``ts = t - offset - drift·t``; returns the last stage time."""
    rng = random.Random(seed)
    t = 0.0
    for _ in range(n):
        base = rng.uniform(50e-6, 150e-6)  # the link's own delay, each leg
        out = base + rng.expovariate(1 / 400e-6) * (rng.random() < 0.7)  # queueing, mostly
        back = base + rng.expovariate(1 / 400e-6) * (rng.random() < 0.7)
        ts = (t + out) - (offset + drift * (t + out))
        est.add(t, ts, t + out + back)
        t += period
    return t


@settings(max_examples=60, deadline=None)
@given(st.floats(-1e3, 1e3), st.floats(-100e-6, 100e-6), st.integers(0, 2**32))
def test_offset_error_stays_within_the_link_jitter(offset: float, drift: float, seed: int) -> None:
    est = ClockEstimator(window=16)
    t = _simulate(est, offset, drift, seed, n=200, period=0.25)
    got = est.offset_at(t)
    assert got is not None
    true = offset + drift * t
    # the min-RTT pick of 16 is nearly undelayed: its skew is the base delays' difference
    assert abs(got - true) <= 150e-6, (got - true) * 1e6
    assert abs(est.drift - drift) <= 20e-6


def test_a_delayed_ping_does_not_move_the_estimate() -> None:
    est = ClockEstimator(window=8)
    for i in range(8):
        est.add(i * 0.25, i * 0.25 + 100e-6 - 5.0, i * 0.25 + 200e-6)  # 100 µs each way
    before = est.offset_at(2.0)
    est.add(2.0, 2.0 + 0.010 - 5.0, 2.0 + 0.010)  # a 10 ms round trip, all on one leg
    assert before is not None and abs(before - 5.0) < 1e-9
    assert est.offset_at(2.0) == before
    assert abs((est.rtt() or 0) - 200e-6) < 1e-12


def test_nonsense_answers_are_ignored() -> None:
    est = ClockEstimator()
    est.add(1.0, float("nan"), 1.1)
    est.add(1.0, 0.5, 0.9)  # answered before it was asked
    assert not est.ready and est.offset_at(1.0) is None

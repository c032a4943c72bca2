"""Properties of the servo safety envelope (puppet.outputs.safety)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from puppet.outputs.safety import Limits, Mode, SafetyEnvelope, stop_speed

N = 3
TOL = 1e-9

values = st.floats(allow_nan=True, allow_infinity=True, width=64)
finite = st.floats(-10.0, 10.0)


@st.composite
def limits(draw: st.DrawFn) -> Limits:
    lo = np.array([draw(st.floats(-3.0, 0.0)) for _ in range(N)])
    hi = lo + np.array([draw(st.floats(0.01, 4.0)) for _ in range(N)])
    vmax = np.array([draw(st.floats(0.1, 10.0)) for _ in range(N)])
    amax = np.array([draw(st.floats(0.5, 100.0)) for _ in range(N)])
    rest = lo + (hi - lo) * draw(st.floats(0.0, 1.0))
    return Limits.build(lo, hi, vmax, amax, rest, vmax * draw(st.floats(0.05, 1.0)), 0.1, 0.5)


target_seq = st.lists(
    st.one_of(st.none(), st.lists(st.one_of(values, finite), min_size=N, max_size=N)),
    min_size=1,
    max_size=60,
)
dts = st.floats(0.001, 0.05)


def run(env: SafetyEnvelope, targets: list[list[float] | None], dt: float, t0: float = 0.0):
    pos, vel = [env.position.copy()], [env.velocity.copy()]
    t = t0
    for tgt in targets:
        t += dt
        arr = None if tgt is None else np.array(tgt, dtype=float)
        env.step(dt, arr, t)
        pos.append(env.position.copy())
        vel.append(env.velocity.copy())
    return np.array(pos), np.array(vel), t


@settings(max_examples=150, deadline=None)
@given(limits(), st.lists(finite, min_size=N, max_size=N), target_seq, dts)
def test_limits_velocity_acceleration_whatever_the_input(lim, present, targets, dt):
    env = SafetyEnvelope(lim)
    inside = np.clip(np.array(present), lim.lower, lim.upper)
    env.enable(inside, 0.0)
    pos, vel, _ = run(env, targets, dt)
    assert np.all(pos >= lim.lower - TOL) and np.all(pos <= lim.upper + TOL)
    assert np.all(np.abs(vel) <= lim.max_velocity * (1 + 1e-9) + TOL)
    dv = np.abs(np.diff(vel, axis=0))
    assert np.all(dv <= lim.max_acceleration * dt * (1 + 1e-6) + 1e-9)
    assert np.all(np.isfinite(pos))


@settings(max_examples=100, deadline=None)
@given(
    limits(),
    st.lists(finite, min_size=N, max_size=N),
    st.lists(finite, min_size=N, max_size=N),
    dts,
)
def test_enable_ramps_from_present_position(lim, present, target, dt):
    env = SafetyEnvelope(lim)
    start = np.clip(np.array(present), lim.lower, lim.upper)
    env.enable(start, 0.0)
    assert np.allclose(env.position, start)
    env.step(dt, np.array(target), dt)
    # the first command is within one step of where the servos are: no jump
    assert np.all(np.abs(env.position - start) <= lim.max_acceleration * dt * dt * (1 + 1e-6) + TOL)


def test_enable_outside_limits_is_clipped_and_reported():
    lim = Limits.build([-1.0], [1.0], [1.0], [10.0])
    env = SafetyEnvelope(lim)
    flagged = env.enable([2.5], 0.0)
    assert flagged.tolist() == [True]
    assert env.position[0] == 1.0


WIDE = 24  # joints per envelope in the input-loss test: one run checks many configurations


@st.composite
def wide_limits(draw: st.DrawFn) -> Limits:
    """``WIDE`` joints at once, drawn as arrays (the envelope is vectorised per joint).

    Time scales are bounded (range ≤ 1.5, rest speed ≥ 0.5, acceleration ≥ 2) so a
    run ends within ~5 simulated seconds; nothing in the envelope depends on scale.
    """

    def arr(lo: float, hi: float) -> np.ndarray:
        return draw(hnp.arrays(np.float64, WIDE, elements=st.floats(lo, hi)))

    lo = arr(-3.0, 0.0)
    hi = lo + arr(0.01, 1.5)
    vmax = arr(0.5, 10.0)
    amax = arr(2.0, 100.0)
    rest = lo + (hi - lo) * arr(0.0, 1.0)
    rest_speed = np.maximum(vmax * arr(0.05, 1.0), 0.5)
    timeout = draw(st.floats(0.0, 0.3))
    hold = draw(st.floats(0.05, 1.0))
    return Limits.build(lo, hi, vmax, amax, rest, rest_speed, timeout, hold)


@settings(max_examples=20, deadline=None)
@given(
    wide_limits(),
    hnp.arrays(np.float64, WIDE, elements=finite),
    hnp.arrays(np.float64, WIDE, elements=finite),
    st.floats(0.005, 0.02),
)
def test_input_loss_holds_then_ramps_to_rest(lim, present, target, dt):
    env = SafetyEnvelope(lim)
    env.enable(np.clip(present, lim.lower, lim.upper), 0.0)
    # drive toward a target for a while, then lose the input
    _pos, _, t = run(env, [target] * 40, dt)
    lost_at = t
    horizon = float(
        np.max((lim.upper - lim.lower) / lim.rest_speed + lim.max_velocity / lim.max_acceleration)
    )
    horizon += lim.input_timeout_s + lim.hold_s + 1.0
    steps = int(horizon / dt) + 10
    speeds = np.empty((steps, lim.size))
    modes = []
    for k in range(steps):
        t += dt
        env.step(dt, None, t)
        speeds[k] = np.abs(env.velocity)
        modes.append(env.mode)
        if env.mode is Mode.RETURN and np.max(np.abs(env.position - lim.rest)) <= 1e-9:
            break
    speeds = speeds[: len(modes)]
    assert Mode.RETURN in modes
    # before the timeout it keeps tracking; then it holds
    k_hold = next(i for i, m in enumerate(modes) if m is not Mode.TRACK)
    assert lim.input_timeout_s - 2 * dt <= (k_hold + 1) * dt <= lim.input_timeout_s + 2 * dt
    assert modes[k_hold] is Mode.HOLD
    assert np.allclose(env.position, lim.rest, atol=1e-9), "reached the rest pose"
    # while returning, speed never rises above the rest speed (it only decays from above)
    ret = speeds[np.array([m is Mode.RETURN for m in modes])]
    assert np.all(ret[1:] <= np.maximum(lim.rest_speed, ret[:-1]) * (1 + 1e-9) + TOL)
    assert t - lost_at <= horizon + 11 * dt


def test_estop_freezes_command():
    lim = Limits.build([-1.0], [1.0], [1.0], [10.0])
    env = SafetyEnvelope(lim)
    env.enable([0.0], 0.0)
    env.step(0.01, np.array([1.0]), 0.01)
    env.estop()
    held = env.position.copy()
    for k in range(10):
        env.step(0.01, np.array([-1.0]), 0.02 + k * 0.01)
    assert np.array_equal(env.position, held)
    assert not env.enabled


@given(st.floats(0.0, 10.0), st.floats(1e-3, 0.1), st.floats(0.1, 100.0))
def test_stop_speed_stops_in_time(d, dt, a):
    v = float(stop_speed(np.array([d]), dt, np.array([a]))[0])
    # move one step at v, then brake at a per step: total travel stays within d
    travel, speed = v * dt, v
    while speed > 0:
        speed = max(0.0, speed - a * dt)
        travel += speed * dt
    assert travel <= d * (1 + 1e-9) + 1e-12


def test_bad_limits_rejected():
    import pytest

    with pytest.raises(ValueError):
        Limits.build([1.0], [0.0], [1.0], [1.0])
    with pytest.raises(ValueError):
        Limits.build([0.0], [1.0], [0.0], [1.0])

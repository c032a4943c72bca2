"""Key reduction: the error bound is never exceeded; real clips reach the target ratio."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.anim.curves import Hermite
from puppet.anim.reduce import reduce_channel

BVH = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "bvh"


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=120),
    st.floats(0.0, 5.0),
    st.floats(0.001, 0.2),
)
def test_error_bound_never_exceeded(values: list[float], tol: float, dt: float) -> None:
    t = np.arange(len(values)) * dt
    keys = reduce_channel(t, values, tol)
    # Evaluate with an independent path: the generic Hermite curve class.
    curve = Hermite(keys.times, keys.values, keys.out_tangents, keys.in_tangents)
    err = np.abs(curve(t) - np.asarray(values))
    assert float(err.max()) <= tol + 1e-9 * max(1.0, float(np.max(np.abs(values))))
    assert len(keys) <= len(values)
    assert keys.times[0] == t[0]


@settings(max_examples=25, deadline=None)
@given(st.integers(20, 300), st.floats(0.0, 6.0), st.floats(0.01, 1.0))
def test_smooth_signals_reduce_well(n: int, phase: float, tol: float) -> None:
    t = np.linspace(0, 4, n)
    y = 30 * np.sin(1.3 * t + phase) + 5 * t
    keys = reduce_channel(t, y, tol)
    assert np.max(np.abs(keys.curve()(t) - y)) <= tol + 1e-9
    assert len(keys) <= max(2, n // 3) or n < 30


def test_constant_channel_is_one_key() -> None:
    k = reduce_channel(np.arange(50.0), np.full(50, 3.0), 0.01)
    assert len(k) == 1 and k.values[0] == 3.0


def test_cubic_is_two_keys() -> None:
    t = np.linspace(0, 1, 200)
    k = reduce_channel(t, t**3 - t, 1e-9)
    assert len(k) == 2


@pytest.mark.slow
def test_mocap_clips_meet_ten_to_one_at_a_tenth_of_a_degree(tmp_path: Path) -> None:
    from puppet.take.convert import import_bvh
    from puppet.take.keys import reduce_take
    from puppet.take.reader import read_take

    clips = sorted(BVH.glob("*.bvh")) if BVH.exists() else []
    if not clips:
        pytest.skip("../shared/data/bvh is not present")
    for clip in clips:
        take = read_take(import_bvh(clip, tmp_path / f"{clip.stem}.mcap"))
        red = reduce_take(take, 0.1, 0.001)
        s = red.summary()
        assert s["max_err_deg"] <= 0.1
        assert red.translations.max_error <= 0.001
        assert s["ratio"] >= 10.0, (clip.name, s)

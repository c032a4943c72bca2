"""Beta-splines: β1 = 1, β2 = 0 is the uniform cubic B-spline; every join is G1 and G2
whatever the bias and tension (checked numerically on the curve); tension pulls the
curve onto its control polygon; a time-keyed spline starts and ends on its end keys."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.interpolate import BSpline

from puppet.anim.curves import BetaSpline, beta_basis_matrix

points = arrays(np.float64, st.tuples(st.integers(2, 7), st.just(3)),
                elements=st.floats(-10.0, 10.0))  # fmt: skip
bias = st.floats(0.2, 5.0)
tension = st.floats(0.0, 20.0)


def _spline(keys: np.ndarray, b1: float = 1.0, b2: float = 0.0) -> BetaSpline:
    return BetaSpline(np.arange(len(keys), dtype=float), keys, b1, b2)


@settings(max_examples=60, deadline=None)
@given(keys=points, u=st.floats(0.0, 1.0))
def test_unit_bias_zero_tension_is_the_uniform_cubic_b_spline(keys: np.ndarray, u: float) -> None:
    s = _spline(keys)
    c = s.control
    ref = BSpline(np.arange(len(c) + 4, dtype=float), c, 3)  # uniform knots
    for j in range(s.segments):
        np.testing.assert_allclose(s.segment(j, u), ref(3.0 + j + u), atol=1e-9)


def test_the_basis_is_a_partition_of_unity_and_the_b_spline_at_one_zero() -> None:
    np.testing.assert_allclose(beta_basis_matrix(2.7, 4.0).sum(axis=0), [1, 0, 0, 0], atol=1e-12)
    bspline = np.array([[1, -3, 3, -1], [4, 0, -6, 3], [1, 3, 3, -3], [0, 0, 0, 1]]) / 6.0
    np.testing.assert_allclose(beta_basis_matrix(1.0, 0.0), bspline, atol=1e-12)
    with pytest.raises(ValueError, match="bias > 0"):
        beta_basis_matrix(0.0, 1.0)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _curvature(d1: np.ndarray, d2: np.ndarray) -> float:
    return float(np.linalg.norm(np.cross(d1, d2)) / np.linalg.norm(d1) ** 3)


@settings(max_examples=60, deadline=None)
@given(keys=arrays(np.float64, (6, 3), elements=st.floats(-10.0, 10.0)), b1=bias, b2=tension)
def test_every_join_is_g1_and_g2(keys: np.ndarray, b1: float, b2: float) -> None:
    s = _spline(keys, b1, b2)
    for j in range(s.segments - 1):
        left = [s.segment(j, 1.0, k) for k in range(3)]
        right = [s.segment(j + 1, 0.0, k) for k in range(3)]
        scale = 1.0 + np.abs(keys).max()
        np.testing.assert_allclose(left[0], right[0], atol=1e-9 * scale)  # C0
        # Barsky's relations: Q'+ = β1·Q'-, Q''+ = β1²·Q''- + β2·Q'-
        np.testing.assert_allclose(right[1], b1 * left[1], atol=1e-8 * scale * b1)
        np.testing.assert_allclose(right[2], b1**2 * left[2] + b2 * left[1],
                                   atol=1e-7 * scale * (b1**2 + b2))  # fmt: skip
        if np.linalg.norm(left[1]) > 1e-3 * scale:  # a regular point: geometric continuity
            np.testing.assert_allclose(_unit(left[1]), _unit(right[1]), atol=1e-6)  # G1
            k_l, k_r = _curvature(left[1], left[2]), _curvature(right[1], right[2])
            assert k_r == pytest.approx(k_l, rel=1e-5, abs=1e-6 / scale)  # G2


def test_tension_pulls_the_curve_onto_its_keys() -> None:
    keys = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 0.0], [3.0, 2.0], [4.0, 0.0]])
    gaps = []
    for b2 in (0.0, 5.0, 50.0, 500.0):
        s = _spline(keys, 1.0, b2)
        gaps.append(np.abs(s(np.arange(1.0, 4.0)) - keys[1:4]).max())
    assert all(a > b for a, b in itertools.pairwise(gaps))
    assert gaps[-1] < 0.02 < gaps[0]


@settings(max_examples=40, deadline=None)
@given(keys=points, b1=bias, b2=tension)
def test_a_timed_spline_starts_and_ends_on_its_end_keys_and_holds(
    keys: np.ndarray, b1: float, b2: float
) -> None:
    times = np.cumsum(np.linspace(0.5, 1.5, len(keys)))
    s = BetaSpline(times, keys, b1, b2)
    np.testing.assert_allclose(s(times[0]), keys[0], atol=1e-9)
    np.testing.assert_allclose(s(times[-1]), keys[-1], atol=1e-9)
    np.testing.assert_allclose(s(times[-1] + 3.0), keys[-1], atol=1e-9)
    assert np.all(s.derivative(times[0] - 1.0) == 0.0)
    # the derivative is the curve's: central differences inside a segment
    t = 0.5 * (s.breaks[0] + s.breaks[1])
    h = 1e-6
    num = (s(t + h) - s(t - h)) / (2 * h)
    np.testing.assert_allclose(s.derivative(t), num, atol=1e-4 * (1 + np.abs(keys).max()))

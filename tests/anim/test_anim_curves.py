"""Curve maths against analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.anim import curves as c


def test_linear_and_step_between_keys() -> None:
    lin = c.Linear([0.0, 2.0, 3.0], [0.0, 4.0, 1.0])
    assert np.allclose(lin([0.0, 1.0, 2.5, 3.0, 9.0]), [0.0, 2.0, 2.5, 1.0, 1.0])
    assert np.allclose(lin.derivative([0.5, 2.5]), [2.0, -3.0])
    step = c.Step([0.0, 1.0, 2.0], [5.0, 6.0, 7.0])
    assert np.allclose(step([-1.0, 0.5, 1.0, 1.99, 5.0]), [5.0, 5.0, 6.0, 6.0, 7.0])


def test_hermite_reproduces_cubic_with_exact_tangents() -> None:
    def f(t: np.ndarray) -> np.ndarray:
        return 2 * t**3 - t**2 + 0.5 * t - 1

    def df(t: np.ndarray) -> np.ndarray:
        return 6 * t**2 - 2 * t + 0.5

    keys = np.array([0.0, 0.3, 1.1, 2.0])
    h = c.Hermite(keys, f(keys), df(keys))
    t = np.linspace(0, 2, 101)
    assert np.allclose(h(t), f(t))
    assert np.allclose(h.derivative(t), df(t))


def test_hermite_holds_outside_and_vector_values() -> None:
    v = np.array([[0.0, 1.0], [1.0, 3.0]])
    h = c.Hermite([0.0, 1.0], v, np.zeros_like(v))
    assert h([-5.0, 0.0, 0.5, 1.0, 7.0]).shape == (5, 2)
    assert np.allclose(h([-5.0, 7.0]), [[0.0, 1.0], [1.0, 3.0]])
    assert np.allclose(h(0.5), [0.5, 2.0])  # symmetric ease with flat tangents


def test_catmull_rom_function_is_exact_on_quadratics() -> None:
    # Central differences are exact for a quadratic on any spacing when the
    # Catmull-Rom tangent is weighted by the intervals; check uniform spacing.
    t = np.linspace(0, 4, 9)
    f = 3 * t**2 - t
    inn, out = c.kochanek_bartels_tangents(t, f)
    assert np.allclose(out[1:-1], 6 * t[1:-1] - 1)
    assert np.allclose(inn, out)


def test_kochanek_bartels_parameters() -> None:
    t = np.array([0.0, 1.0, 2.0])
    v = np.array([0.0, 1.0, 0.0])
    inn, out = c.kochanek_bartels_tangents(t, v, tension=1.0)
    assert np.allclose(inn, 0) and np.allclose(out, 0)
    # Continuity ≠ 0 breaks the tangent: in ≠ out at the middle key.
    inn, out = c.kochanek_bartels_tangents(t, v, continuity=0.5)
    assert not np.isclose(inn[1], out[1])
    # Bias +1 takes the tangent from the previous segment only.
    inn, out = c.kochanek_bartels_tangents(t, v, bias=1.0)
    assert np.isclose(out[1], 1.0) and np.isclose(inn[1], 1.0)
    kb = c.KochanekBartels(t, v, 0.0, 0.0, 0.0)
    assert np.allclose(kb(t), v)


def test_auto_tangents_break_selected_key() -> None:
    t = np.array([0.0, 1.0, 2.0])
    v = np.array([0.0, 1.0, 0.0])
    inn, out = c.auto_tangents(t, v, broken=[False, True, False])
    assert inn[1] == pytest.approx(1.0) and out[1] == pytest.approx(-1.0)
    inn, out = c.auto_tangents(t, v)
    assert inn[1] == pytest.approx(0.0) == out[1]


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_catmull_rom_interpolates_points_and_is_c1(alpha: float) -> None:
    pts = np.array(
        [[0.0, 0.0, 0.0], [1.0, 2.0, 0.0], [3.0, 2.5, 1.0], [4.0, 0.0, 0.5], [6.0, 1.0, 0.0]]
    )
    cr = c.CatmullRom(pts, alpha=alpha)
    assert np.allclose(cr(np.arange(5.0)), pts)
    # The derivative agrees with finite differences.
    u = np.array([0.3, 1.7, 2.5])
    eps = 1e-6
    fd = (cr(u + eps) - cr(u - eps)) / (2 * eps)
    assert np.allclose(cr.derivative(u), fd, atol=1e-5)
    # C1 in the knot parameter, so in u the tangent keeps its direction (G1).
    left, right = cr.derivative(2.0 - 1e-9), cr.derivative(2.0 + 1e-9)
    assert np.allclose(left / np.linalg.norm(left), right / np.linalg.norm(right), atol=1e-6)
    if alpha == 0.0:
        assert np.allclose(left, right, atol=1e-6)


def test_catmull_rom_uniform_on_collinear_even_points_is_linear() -> None:
    pts = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    cr = c.CatmullRom(pts, alpha=0.0)
    u = np.linspace(0, 3, 31)
    assert np.allclose(cr(u)[:, 0], u)


def test_bezier_matches_polynomial_and_splits() -> None:
    ctrl = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0], [4.0, 0.0]])
    b = c.Bezier(ctrl)
    u = np.linspace(0, 1, 21)
    expected = (
        np.outer((1 - u) ** 3, ctrl[0])
        + np.outer(3 * u * (1 - u) ** 2, ctrl[1])
        + np.outer(3 * u**2 * (1 - u), ctrl[2])
        + np.outer(u**3, ctrl[3])
    )
    assert np.allclose(b(u), expected)
    left, right = b.split(0.3)
    assert np.allclose(left(1.0), b(0.3)) and np.allclose(right(0.5), b(0.3 + 0.7 * 0.5))
    eps = 1e-6
    assert np.allclose(b.derivative(0.4), (b(0.4 + eps) - b(0.4 - eps)) / (2 * eps), atol=1e-5)


def test_bezier_spline_from_hermite_matches_hermite() -> None:
    p = np.array([[0.0], [1.0], [0.5]])
    m = np.array([[1.0], [0.0], [-2.0]])
    spline = c.BezierSpline.from_hermite(p, m)
    h = c.Hermite([0.0, 1.0, 2.0], p, m)
    u = np.linspace(0, 2, 41)
    assert np.allclose(spline(u), h(u))


def test_bspline_partition_of_unity_and_linear_precision() -> None:
    ctrl = np.column_stack([np.arange(7.0), 2 * np.arange(7.0) + 1])
    b = c.BSpline(ctrl, degree=3)
    lo, hi = b.domain
    u = np.linspace(lo, hi, 50)
    pts = b(u)
    # A uniform cubic B-spline on collinear, evenly spaced points is that line.
    assert np.allclose(pts[:, 1], 2 * pts[:, 0] + 1)
    assert np.allclose(pts[:, 0], u - 2)  # x = u - (p+1)/2 for uniform knots 0..n+p


def test_clamped_bspline_of_degree_n_is_bezier() -> None:
    ctrl = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 2.0], [4.0, 0.0]])
    b = c.BSpline(ctrl, degree=3, knots=[0, 0, 0, 0, 1, 1, 1, 1])
    u = np.linspace(0, 1, 17)
    assert np.allclose(b(u), c.Bezier(ctrl)(u))
    eps = 1e-6
    fd = (b(0.5 + eps) - b(0.5 - eps)) / (2 * eps)
    assert np.allclose(b.derivative(0.5), fd, atol=1e-5)


def test_nurbs_quarter_circle_is_exact() -> None:
    arc = c.nurbs_circle_quarter(2.0)
    u = np.linspace(0, 1, 33)
    r = np.linalg.norm(arc(u), axis=1)
    assert np.allclose(r, 2.0)
    d = arc.derivative(u)
    assert np.allclose(np.sum(d * arc(u), axis=1), 0.0, atol=1e-9)  # tangent ⟂ radius


def test_repeated_knot_breaks_continuity() -> None:
    ctrl = np.array([[0.0, 0.0], [1.0, 1.0], [2.0, 0.0], [3.0, 1.0], [4.0, 0.0]])
    b = c.BSpline(ctrl, degree=2, knots=[0, 0, 0, 1, 1, 2, 2, 2])
    # Multiplicity 2 at u=1 for a quadratic: C0 and interpolates control point 2.
    assert np.allclose(b(1.0), ctrl[2])
    assert not np.allclose(b.derivative(1.0 - 1e-9), b.derivative(1.0 + 1e-9), atol=1e-3)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.floats(-10, 10), min_size=3, max_size=8),
    st.floats(-0.9, 0.9),
    st.floats(-0.9, 0.9),
    st.floats(-0.9, 0.9),
)
def test_kb_interpolates_keys(
    values: list[float], tension: float, cont: float, bias: float
) -> None:
    t = np.cumsum(np.linspace(0.5, 1.5, len(values)))
    kb = c.KochanekBartels(t, values, tension, cont, bias)
    assert np.allclose(kb(t), values)

"""Matrix against quaternion interpolation of a rigid body's orientation: lerping the
matrix entries shrinks the body mid-way (its determinant and scale drop), slerp keeps
a rotation at constant angular speed."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.anim import quat
from puppet.anim.rigid import interpolate_rotation, keyed_rotation

unit4 = arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(
    lambda q: np.linalg.norm(q) > 0.1
)


def _rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_half_way_through_a_quarter_turn_the_matrix_shrinks_the_body() -> None:
    a, b = np.eye(3), _rot_z(90.0)
    m = interpolate_rotation(a, b, 0.5, "matrix")
    q = interpolate_rotation(a, b, 0.5, "quat")
    assert np.linalg.det(m) == pytest.approx(0.5)  # cos²45°: the plane of the turn shrinks
    assert np.linalg.norm(m[:, 0]) == pytest.approx(math.cos(math.radians(45.0)))
    assert np.linalg.det(q) == pytest.approx(1.0)
    np.testing.assert_allclose(q, _rot_z(45.0), atol=1e-12)
    # half a turn: the matrix lerp collapses the body onto its axis
    assert abs(np.linalg.det(interpolate_rotation(a, _rot_z(180.0), 0.5, "matrix"))) < 1e-12


@settings(max_examples=80, deadline=None)
@given(qa=unit4, qb=unit4, u=st.floats(0.05, 0.95))
def test_slerp_stays_a_rotation_and_the_lerp_never_grows(
    qa: np.ndarray, qb: np.ndarray, u: float
) -> None:
    a, b = quat.to_matrix(quat.normalize(qa)), quat.to_matrix(quat.normalize(qb))
    q = interpolate_rotation(a, b, u, "quat")
    np.testing.assert_allclose(q @ q.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(q) == pytest.approx(1.0, abs=1e-9)
    m = interpolate_rotation(a, b, u, "matrix")
    angle = float(quat.angle_between(quat.from_matrix(a), quat.from_matrix(b)))
    det = float(np.linalg.det(m))
    assert det <= 1.0 + 1e-9
    if angle > 0.2:  # a real turn between the keys: the matrix is no rotation mid-way
        assert det < 1.0 - 1e-4
        assert np.abs(m @ m.T - np.eye(3)).max() > 1e-4


def test_slerp_turns_at_constant_angular_speed_the_lerp_does_not() -> None:
    a, b = np.eye(3), _rot_z(120.0)
    us = np.linspace(0.0, 1.0, 9)

    def angle(m: np.ndarray) -> float:
        return math.degrees(math.atan2(m[1, 0], m[0, 0]))

    q_angles = [angle(interpolate_rotation(a, b, u, "quat")) for u in us]
    m_angles = [angle(interpolate_rotation(a, b, u, "matrix")) for u in us]
    np.testing.assert_allclose(np.diff(q_angles), 15.0, atol=1e-9)
    assert np.ptp(np.diff(m_angles)) > 5.0  # slow at the ends, fast in the middle


def test_keys_hold_outside_and_bad_methods_are_refused() -> None:
    times, mats = [0.0, 1.0], [np.eye(3), _rot_z(90.0)]
    np.testing.assert_allclose(keyed_rotation(times, mats, -1.0), np.eye(3))
    np.testing.assert_allclose(keyed_rotation(times, mats, 2.0, "matrix"), _rot_z(90.0))
    with pytest.raises(ValueError, match="quat or matrix"):
        interpolate_rotation(np.eye(3), np.eye(3), 0.5, "euler")  # type: ignore[arg-type]

"""The numpy stage's component-first rotation helpers equal their definitions (its chains
are checked against the plain-float path in test_dynamics_kernel.py)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.dynamics.stage import _euler, _shortest_arc

_ORDERS = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")


def _axis_matrix(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_shortest_arc_turns_u_onto_w_about_their_normal(seed: int) -> None:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(12, 3))
    w = rng.normal(size=(12, 3))
    w[0] = -2.0 * u[0]  # a half turn: no unique axis, the identity
    w[1] = 3.0 * u[1]
    r = _shortest_arc(u, w)
    un = u / np.linalg.norm(u, axis=1, keepdims=True)
    wn = w / np.linalg.norm(w, axis=1, keepdims=True)
    assert np.allclose(r[0], np.eye(3))
    assert np.allclose(np.einsum("bij,bj->bi", r[1:], un[1:]), wn[1:], atol=1e-12)
    axis = np.cross(un[1:], wn[1:])
    assert np.allclose(np.einsum("bij,bj->bi", r[1:], axis), axis, atol=1e-12)
    assert np.allclose(r @ np.swapaxes(r, 1, 2), np.eye(3), atol=1e-12)


@settings(max_examples=50, deadline=None)
@given(
    order=st.sampled_from(_ORDERS),
    angles=st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3),
    turns=st.integers(-2, 2),
)
def test_euler_reads_back_the_angles_near_the_last_value(
    order: str, angles: list[float], turns: int
) -> None:
    r = np.eye(3)
    for axis, angle in zip(("xyz".index(a) for a in order), angles, strict=True):
        r = r @ _axis_matrix(axis, angle)
    near = np.array([angles]) + 2.0 * math.pi * turns
    got = _euler(r[None], order, near)
    assert np.allclose(got, near, atol=1e-9)

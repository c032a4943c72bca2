"""The restructured spring chains (one matmul a sub-step, capsule tests component first)
move like the plain reference written term by term, and the stage's component-first
rotation helpers equal their definitions."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from reference_sim import ReferenceChains

from puppet.dynamics.sim import ChainParams, SpringChains
from puppet.dynamics.stage import _euler, _shortest_arc

_ORDERS = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")


def _axis_matrix(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = (axis + 1) % 3, (axis + 2) % 3
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n_chains=st.integers(1, 4),
    n_colliders=st.integers(0, 4),
    loop_hz=st.sampled_from([250.0, 333.0, 1000.0]),
    ground=st.booleans(),
    follow=st.sampled_from(["none", "some", "all"]),
)
def test_fast_chains_equal_the_reference(
    seed: int, n_chains: int, n_colliders: int, loop_hz: float, ground: bool, follow: str
) -> None:
    rng = np.random.default_rng(seed)
    chains = []
    for _ in range(n_chains):
        n = int(rng.integers(1, 6))
        mass = float(rng.uniform(0.02, 0.2))
        chains.append(
            ChainParams(
                tuple(float(v) for v in rng.uniform(0.03, 0.1, n)),
                stiffness=float(rng.uniform(0.0, 30.0)),
                drag=float(rng.uniform(0.0, 0.5)),
                mass=mass,
                gravity=(0.0, -float(rng.uniform(0.0, 9.81)), 0.0),
                radius=0.02,
                ground=0.8 if ground else None,
                colliders=tuple(int(k) for k in np.flatnonzero(rng.random(n_colliders) < 0.7)),
                follow_parent=follow == "all" or (follow == "some" and bool(rng.random() < 0.5)),
            )
        )
    radii = [float(r) for r in rng.uniform(0.02, 0.08, n_colliders)]
    fast = SpringChains(chains, radii, 1000.0)
    ref = ReferenceChains(chains, radii, 1000.0)
    width = max(len(p.lengths) for p in chains)
    base = rng.normal(0.0, 0.05, (n_chains, width, 3))
    for i, p in enumerate(chains):
        base[i, len(p.lengths) :] = 0.0
    centres = rng.uniform(-0.15, 0.15, (n_colliders, 2, 3)) + np.array([0.0, 0.9, 0.0])
    for tick in range(25):
        t = tick / loop_hz
        anchor = np.array([[0.1 * math.sin(9.0 * t + c), 1.0, 0.0] for c in range(n_chains)])
        bones = base * (1.0 + 0.3 * math.sin(7.0 * t))
        capsules = centres + 0.05 * math.sin(5.0 * t)
        fast.advance(t, anchor, bones, capsules)
        ref.advance(t, anchor, bones, capsules)
        assert fast.steps == ref.steps
        assert np.allclose(fast.x, ref.x, rtol=0.0, atol=1e-9)
        assert np.allclose(fast.x_prev, ref.x_prev, rtol=0.0, atol=1e-9)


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

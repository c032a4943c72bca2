"""Quaternion log/exp and product: the maps gap filling and smoothing rely on."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.anim import qcurve
from puppet.anim.quat import angle_between, from_euler, to_matrix

angles = st.lists(st.floats(-3.1, 3.1), min_size=3, max_size=3)


@settings(max_examples=80, deadline=None)
@given(angles, angles)
def test_log_exp_and_product(a: list[float], b: list[float]) -> None:
    p, q = from_euler(np.array(a), "zxy"), from_euler(np.array(b), "zxy")
    # exp ∘ log is the identity on orientations (q and -q agree)
    assert float(angle_between(qcurve.exp(qcurve.log(q)), q)) < 1e-6
    # |log q| is half the rotation angle
    assert np.isclose(2 * np.linalg.norm(qcurve.log(q)), angle_between(np.array([1.0, 0, 0, 0]), q))
    # the product composes rotations like their matrices
    assert np.allclose(to_matrix(qcurve.mul(p, q)), to_matrix(p) @ to_matrix(q), atol=1e-9)
    assert np.allclose(np.abs(qcurve.mul(q, qcurve.conj(q))), [1.0, 0, 0, 0], atol=1e-9)

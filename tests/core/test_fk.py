"""Forward kinematics against hand-computed poses; limits are never exceeded."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.config import load
from puppet.rig import ForwardKinematics, JointKind, JointSpec, Pose, Skeleton

DEMO = load().skeleton()


def arm() -> Skeleton:
    return Skeleton(
        [
            JointSpec("root", None, kind=JointKind.FREE),
            JointSpec("shoulder", "root", (0, 1, 0), JointKind.HINGE, axis=(0, 0, 1)),
            JointSpec(
                "elbow",
                "shoulder",
                (1, 0, 0),
                JointKind.HINGE,
                axis=(0, 0, 1),
                limits=((0.0, math.radians(150)),),
            ),
            JointSpec("hand", "elbow", (1, 0, 0)),
        ]
    )


def solve(sk: Skeleton, **values: float) -> Pose:
    pose = Pose(sk)
    for k, v in values.items():
        pose.q[sk.dof_index[k.replace("__", ".")]] = v
    sk.clamp(pose.q)
    ForwardKinematics(sk).compute(pose)
    return pose


def test_planar_two_link_matches_hand_computation() -> None:
    a, b = 0.3, 0.7
    pose = solve(arm(), shoulder=a, elbow=b)
    expected = np.array([math.cos(a) + math.cos(a + b), 1 + math.sin(a) + math.sin(a + b), 0])
    assert np.allclose(pose.position("hand"), expected)
    # the hand's orientation is the sum of the hinge angles about z
    rot = pose.world[arm().index["hand"], :3, :3]
    assert np.isclose(math.atan2(rot[1, 0], rot[0, 0]), a + b)


def test_free_root_translates_and_rotates() -> None:
    pose = solve(arm(), root__tx=2.0, root__y=math.pi / 2)
    # rotating 90° about y maps +x to −z
    assert np.allclose(pose.position("shoulder"), [2, 1, 0])
    assert np.allclose(pose.position("elbow"), [2, 1, -1])


def test_ball_order_is_left_to_right() -> None:
    sk = Skeleton(
        [JointSpec("r", None, kind=JointKind.BALL, order="zxy"), JointSpec("t", "r", (0, 0, 1))]
    )
    pose = solve(sk, r__z=0.4, r__x=0.5, r__y=0.6)

    def rot(axis: str, t: float) -> np.ndarray:
        c, s = math.cos(t), math.sin(t)
        return {
            "x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]),
        }[axis]

    expected = rot("z", 0.4) @ rot("x", 0.5) @ rot("y", 0.6) @ np.array([0, 0, 1.0])
    assert np.allclose(pose.position("t"), expected)


@given(arrays(np.float64, 42, elements=st.floats(-20, 20)))
@settings(max_examples=50)
def test_demo_limits_never_exceeded(q: np.ndarray) -> None:
    sk = DEMO
    pose = Pose(sk)
    pose.q[:] = q
    sk.clamp(pose.q)
    assert np.all(pose.q >= sk.lower) and np.all(pose.q <= sk.upper)
    ForwardKinematics(sk).compute(pose)
    # rigid: bone lengths are kept whatever the angles
    for j in range(1, sk.n_joints):
        p = sk.parents[j]
        length = np.linalg.norm(pose.world[j, :3, 3] - pose.world[p, :3, 3])
        assert math.isclose(length, np.linalg.norm(sk.offsets[j]), rel_tol=1e-9, abs_tol=1e-12)
    rots = pose.world[:, :3, :3]
    assert np.allclose(np.einsum("nij,nkj->nik", rots, rots), np.eye(3), atol=1e-9)


def test_rest_pose_is_offsets_summed() -> None:
    sk = load().skeleton()
    pose = Pose(sk)
    pose.q[:] = 0
    ForwardKinematics(sk).compute(pose)
    for j in range(sk.n_joints):
        total, k = np.zeros(3), j
        while k >= 0:
            total += sk.offsets[k]
            k = sk.parents[k]
        assert np.allclose(pose.world[j, :3, 3], total)


def test_skeleton_is_immutable() -> None:
    sk = arm()
    import pytest

    with pytest.raises(ValueError):
        sk.offsets[0, 0] = 1.0
    with pytest.raises(ValueError):
        sk.lower[0] = 1.0


def test_chain() -> None:
    sk = arm()
    assert [sk.names[i] for i in sk.chain("shoulder", "hand")] == ["shoulder", "elbow", "hand"]

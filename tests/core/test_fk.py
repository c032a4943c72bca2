"""Forward kinematics against hand-computed poses; limits are never exceeded."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.config import load
from puppet.rig import ForwardKinematics, JointKind, JointSpec, Pose, Skeleton
from puppet.rig.subtree import Frames, SubtreeFK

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


def _naive_world(sk: Skeleton, q: np.ndarray) -> np.ndarray:
    """World matrices joint by joint, straight from the skeleton's definition."""
    world = np.zeros((sk.n_joints, 4, 4))
    for j in range(sk.n_joints):
        local = np.eye(4)
        local[:3, 3] = sk.offsets[j]
        for d in range(sk.dof_slices[j].start, sk.dof_slices[j].stop):
            axis, v = sk.dof_axis[d], q[d]
            if sk.dof_kind[d] == 1:  # translation
                local[:3, 3] += axis * v
            else:
                x, y, z = axis
                k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
                local[:3, :3] = local[:3, :3] @ (
                    np.eye(3) + math.sin(v) * k + (1 - math.cos(v)) * k @ k
                )
        p = sk.parents[j]
        world[j] = local if p < 0 else world[p] @ local
    return world


kinds = st.sampled_from([JointKind.HINGE, JointKind.BALL, JointKind.PRISMATIC, JointKind.FIXED])


@st.composite
def random_trees(draw: st.DrawFn) -> Skeleton:
    """Trees of any shape (deep chains and bushes), every joint kind, odd axes."""
    n = draw(st.integers(1, 24))
    coord = st.floats(-1, 1)
    joints = [JointSpec("j0", None, kind=draw(st.sampled_from([JointKind.FREE, JointKind.BALL])))]
    for i in range(1, n):
        parent = draw(st.integers(max(0, i - 4), i - 1))
        signed = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
        odd = st.tuples(coord, coord, st.floats(0.1, 1))
        axis = draw(st.one_of(st.sampled_from(signed), odd))  # ±x/y/z take a faster path
        offset = (draw(coord), draw(coord), draw(coord))
        order = draw(st.sampled_from(["xyz", "zxy", "yzx", "zyx"]))
        joints.append(JointSpec(f"j{i}", f"j{parent}", offset, draw(kinds), axis, order))
    return Skeleton(joints)


@given(random_trees(), st.integers(0, 2**32 - 1))
@settings(max_examples=60, deadline=None)
def test_fk_matches_joint_by_joint_composition(sk: Skeleton, seed: int) -> None:
    # FK composes by pointer jumping; this checks it against the plain recursion.
    q = np.random.default_rng(seed).uniform(-3, 3, sk.n_dofs)
    fk, pose = ForwardKinematics(sk), Pose(sk)
    pose.q[:] = q
    fk.compute(pose)
    expected = _naive_world(sk, q)
    assert np.allclose(pose.world, expected, atol=1e-9)
    local = np.tile(np.eye(4), (sk.n_joints, 1, 1))
    fk.local(q, local)
    parents = np.where(sk.parents < 0, np.arange(sk.n_joints), sk.parents)
    composed = np.where((sk.parents < 0)[:, None, None], local, pose.world[parents] @ local)
    assert np.allclose(pose.world, composed, atol=1e-9)
    wide = np.zeros((sk.n_joints, 4, 8))  # a strided destination gets the same matrices
    fk.local(q, wide[:, :, 2:6])
    assert np.array_equal(wide[:, :, 2:6], local) and not wide[:, :, :2].any()
    # a second pose through the same instance: no state leaks between calls
    pose.q[:] = 0.5 * q
    fk.compute(pose)
    assert np.allclose(pose.world, _naive_world(sk, 0.5 * q), atol=1e-9)


def test_jump_tables_reach_every_ancestor() -> None:
    from puppet.rig.fk import jump_tables

    parents = np.array([-1, 0, 1, 2, 3, 4, 5, 6, 7, 0])  # a 9-deep chain and a leaf
    tables = jump_tables(parents)
    assert len(tables) == 4  # ⌈log2(9 + 1)⌉ rounds
    assert list(tables[0]) == [10, 0, 1, 2, 3, 4, 5, 6, 7, 0]
    assert list(tables[1]) == [10, 10, 0, 1, 2, 3, 4, 5, 6, 10]
    assert jump_tables(np.array([-1, -1])) == []


@given(random_trees(), st.integers(0, 2**32 - 1), st.data())
@settings(max_examples=60, deadline=None)
def test_subtree_fk_matches_the_whole_pass(sk: Skeleton, seed: int, data: st.DataObject) -> None:
    # The plain-float FK of some subtrees (the dynamics stage's) against ForwardKinematics.
    q = np.random.default_rng(seed).uniform(-3, 3, sk.n_dofs)
    pose = Pose(sk)
    pose.q[:] = q
    ForwardKinematics(sk).compute(pose)
    roots = data.draw(st.lists(st.integers(0, sk.n_joints - 1), min_size=1, max_size=3))
    inputs = Frames()
    subtree = SubtreeFK(sk, roots, inputs)
    rows = pose.world[:, :3, :].reshape(len(pose.world), 12)
    inputs.read(rows[inputs.joints].reshape(-1).tolist())
    subtree.compute(q.tolist())
    below = {j for j in range(sk.n_joints) if any(r in _ancestors(sk, j) for r in roots)}
    assert subtree.joints == sorted(below)
    got = np.array(subtree.write()).reshape(-1, 12)
    assert np.allclose(got, rows[subtree.joints], atol=1e-9)
    assert all(j not in below for j in inputs.joints)


def _ancestors(sk: Skeleton, j: int) -> set[int]:
    """j and every joint above it."""
    out = {j}
    while sk.parents[j] >= 0:
        j = int(sk.parents[j])
        out.add(j)
    return out

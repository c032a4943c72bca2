"""Pose → vertex arrays, without GL."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.view import geometry


def _posed(skeleton: Skeleton, q: np.ndarray) -> Pose:
    pose = Pose(skeleton)
    pose.q[:] = q
    skeleton.clamp(pose.q)
    ForwardKinematics(skeleton).compute(pose)
    return pose


@settings(max_examples=30, deadline=None)
@given(data=st.data())
def test_bone_lines_join_parent_and_child_joints(skeleton: Skeleton, data: st.DataObject) -> None:
    q = data.draw(arrays(float, skeleton.n_dofs, elements=st.floats(-2.0, 2.0)))
    pose = _posed(skeleton, q)
    lines = geometry.bone_lines(pose.world, skeleton.parents)
    assert lines.shape == (2 * (skeleton.n_joints - 1), 6)
    assert lines.dtype == np.float32
    for k, child in enumerate(np.flatnonzero(skeleton.parents >= 0)):
        parent = skeleton.parents[child]
        np.testing.assert_allclose(lines[2 * k, :3], pose.world[parent, :3, 3], atol=1e-6)
        np.testing.assert_allclose(lines[2 * k + 1, :3], pose.world[child, :3, 3], atol=1e-6)


def test_octahedra_apexes_sit_on_joints_and_normals_are_unit(skeleton: Skeleton) -> None:
    pose = _posed(skeleton, skeleton.rest_q)
    tris = geometry.bone_octahedra(pose.world, skeleton.parents)
    seg = geometry.bone_segments(skeleton.parents)
    assert tris.shape == (len(seg) * 24, 9)
    np.testing.assert_allclose(np.linalg.norm(tris[:, 3:6], axis=1), 1.0, atol=1e-5)
    first = tris.reshape(len(seg), 24, 9)[:, 0, :3]  # face 0 starts at the parent apex
    np.testing.assert_allclose(first, pose.world[seg[:, 0], :3, 3], atol=1e-6)
    # Every bone vertex lies within its bone's bounding sphere.
    a = pose.world[seg[:, 0], :3, 3]
    b = pose.world[seg[:, 1], :3, 3]
    mid, half = (a + b) / 2, np.linalg.norm(b - a, axis=1) / 2
    d = np.linalg.norm(tris.reshape(len(seg), 24, 9)[..., :3] - mid[:, None], axis=2)
    assert np.all(d <= half[:, None] + 1e-6)


def test_zero_length_bones_are_skipped() -> None:
    world = np.tile(np.eye(4), (2, 1, 1))
    assert geometry.bone_octahedra(world, np.array([-1, 0])).shape == (0, 9)


def test_grid_lies_on_the_floor_with_brighter_major_lines() -> None:
    g = geometry.grid_lines(half_size=1.0, step=0.25, major_every=4)
    assert len(g) == 2 * 2 * 9  # 9 lines each way, 2 vertices each
    assert np.all(g[:, 1] == 0.0)
    assert np.abs(g[:, [0, 2]]).max() == 1.0
    colours = {tuple(c) for c in g[:, 3:].round(3)}
    assert len(colours) == 2


def test_axes_are_red_green_blue_along_xyz() -> None:
    a = geometry.axes_lines(0.5, (1.0, 0.0, 0.0))
    np.testing.assert_allclose(a[1::2, :3] - a[0::2, :3], np.eye(3) * 0.5)
    np.testing.assert_allclose(a[0::2, 3:], np.eye(3))


def test_joint_axes_follow_each_joint_frame(skeleton: Skeleton) -> None:
    q = skeleton.rest_q.copy()
    q[skeleton.dof_index["pelvis.y"]] = np.pi / 2
    pose = _posed(skeleton, q)
    lines = geometry.joint_axes(pose.world, length=1.0)
    # Pelvis turned 90° about Y: its local X now points along world -Z.
    np.testing.assert_allclose(lines[1, :3] - lines[0, :3], [0.0, 0.0, -1.0], atol=1e-9)


@given(arrays(float, (5, 3), elements=st.floats(-10, 10)))
def test_cross_markers_are_centred_on_their_points(points: np.ndarray) -> None:
    m = geometry.cross_markers(points, size=0.1)
    centres = ((m[0::2, :3] + m[1::2, :3]) / 2).reshape(5, 3, 3)
    np.testing.assert_allclose(centres, np.repeat(points[:, None], 3, axis=1), atol=1e-5)


def test_ik_coordinates_group_into_goals() -> None:
    names = ["elbow_l", "ik.hand_l.x", "ik.hand_l.z", "ik.head.y", "ik.bad"]
    goals = geometry.targets_from_values(names, np.array([9.0, 1.0, 3.0, 2.0, 7.0]))
    assert set(goals) == {"hand_l", "head"}
    np.testing.assert_allclose(goals["hand_l"], [1.0, 0.0, 3.0])
    np.testing.assert_allclose(goals["head"], [0.0, 2.0, 0.0])

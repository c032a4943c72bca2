"""The procedural character and linear-blend skinning (CPU reference)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.view.mesh import MAX_INFLUENCES, character_mesh, mesh_with_triangles, skin_cpu


@pytest.fixture(scope="module")
def mesh(skeleton: Skeleton):  # type: ignore[no-untyped-def]
    return character_mesh(skeleton, 2)


def _world(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    pose = Pose(skeleton)
    pose.q[:] = q
    ForwardKinematics(skeleton).compute(pose)
    return pose.world.copy()


def test_mesh_is_well_formed(skeleton: Skeleton, mesh) -> None:  # type: ignore[no-untyped-def]
    n = len(mesh.positions)
    assert mesh.indices.max() < n and mesh.indices.min() >= 0
    assert mesh.joints.shape == (n, MAX_INFLUENCES) == mesh.weights.shape
    np.testing.assert_allclose(mesh.weights.sum(axis=1), 1.0, atol=1e-5)
    assert np.all(mesh.weights >= 0)
    assert mesh.joints.max() < skeleton.n_joints
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-4)
    # Some vertices blend (near joints), most follow one bone rigidly.
    influences = (mesh.weights > 1e-6).sum(axis=1)
    assert influences.max() >= 2 and np.mean(influences == 1) > 0.3


def test_every_joint_with_a_bone_owns_skin(skeleton: Skeleton, mesh) -> None:  # type: ignore[no-untyped-def]
    owners = set(mesh.joints[mesh.weights > 0.5].tolist())
    for j in range(skeleton.n_joints):
        if skeleton.children[j] and np.linalg.norm(skeleton.offsets[skeleton.children[j][0]]) > 0:
            assert j in owners, skeleton.names[j]


def test_rest_pose_skins_to_the_bind_pose(skeleton: Skeleton, mesh) -> None:  # type: ignore[no-untyped-def]
    p, n = skin_cpu(mesh, _world(skeleton, skeleton.rest_q))
    np.testing.assert_allclose(p, mesh.positions, atol=1e-5)
    np.testing.assert_allclose(n, mesh.normals, atol=1e-4)


def test_moving_the_root_moves_every_vertex_rigidly(skeleton: Skeleton, mesh) -> None:  # type: ignore[no-untyped-def]
    q = skeleton.rest_q.copy()
    q[skeleton.dof_index["pelvis.y"]] = 0.7
    world = _world(skeleton, q)
    p, _ = skin_cpu(mesh, world)
    rot = world[0, :3, :3]
    pivot = world[0, :3, 3]
    expected = (mesh.positions - pivot) @ rot.T + pivot
    np.testing.assert_allclose(p, expected, atol=1e-5)


@settings(max_examples=15, deadline=None)
@given(angle=st.floats(-2.5, 0.0))
def test_forearm_skin_follows_the_elbow_and_stays_near_the_bone(
    skeleton: Skeleton,
    mesh,
    angle: float,  # type: ignore[no-untyped-def]
) -> None:
    q = skeleton.rest_q.copy()
    q[skeleton.dof_index["elbow_l"]] = angle
    world = _world(skeleton, q)
    p, _ = skin_cpu(mesh, world)
    e, w = skeleton.index["elbow_l"], skeleton.index["wrist_l"]
    rigid = (mesh.joints[:, 0] == e) & (mesh.weights[:, 0] > 0.999)
    assert rigid.any()
    local = (mesh.positions[rigid] - _world(skeleton, skeleton.rest_q)[e, :3, 3]).astype(float)
    expected = local @ world[e, :3, :3].T + world[e, :3, 3]
    np.testing.assert_allclose(p[rigid], expected, atol=1e-5)
    # Skin weighted to the forearm stays within its capsule radius of the bone segment.
    a, b = world[e, :3, 3], world[w, :3, 3]
    d = b - a
    s = np.clip(((p[rigid] - a) @ d) / (d @ d), 0.0, 1.0)
    dist = np.linalg.norm(p[rigid] - (a + s[:, None] * d), axis=1)
    assert dist.max() < 0.05 + 1e-4


@settings(max_examples=10, deadline=None)
@given(data=st.data())
def test_skinned_normals_stay_unit(skeleton: Skeleton, mesh, data: st.DataObject) -> None:  # type: ignore[no-untyped-def]
    q = data.draw(arrays(float, skeleton.n_dofs, elements=st.floats(-1.5, 1.5)))
    _, n = skin_cpu(mesh, _world(skeleton, q))
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-6)


def test_resolution_scales_triangles(skeleton: Skeleton) -> None:
    small = character_mesh(skeleton, 1).n_triangles
    big = character_mesh(skeleton, 4).n_triangles
    assert big > 6 * small
    assert mesh_with_triangles(skeleton, 20_000).n_triangles >= 20_000


def test_triangles_are_wound_counter_clockwise_outward(skeleton: Skeleton) -> None:
    # The renderer culls back faces; that is only right if every face is CCW seen from outside.
    mesh = character_mesh(skeleton, 3)
    p = mesh.positions[mesh.indices].astype(float)
    face = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area = np.linalg.norm(face, axis=1)
    assert area.min() > 1e-10  # no degenerate triangles padding the count
    outward = (face * mesh.normals[mesh.indices].mean(axis=1)).sum(axis=1)
    assert np.all(outward > 0)


def test_live_view_uses_a_lighter_mesh_on_a_software_rasteriser() -> None:
    from types import SimpleNamespace

    from puppet.view.mesh import MESH_RESOLUTION, SOFTWARE_MESH_RESOLUTION, live_mesh_resolution

    llvmpipe = SimpleNamespace(info={"GL_RENDERER": "llvmpipe (LLVM 15.0.7, 256 bits)"})
    gpu = SimpleNamespace(info={"GL_RENDERER": "NVIDIA GeForce RTX 3070/PCIe/SSE2"})
    assert live_mesh_resolution(llvmpipe) == SOFTWARE_MESH_RESOLUTION < MESH_RESOLUTION
    assert live_mesh_resolution(gpu) == MESH_RESOLUTION
    assert live_mesh_resolution(SimpleNamespace()) == MESH_RESOLUTION  # no info: full detail

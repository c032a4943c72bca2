"""Lattices on the character mesh's bind pose (no GL): what moves, by how much, normals."""

from __future__ import annotations

import time

import numpy as np
import pytest

from puppet.deform.config import DeformSection, DeformSpec
from puppet.deform.mesh import MeshDeformer
from puppet.rig.skeleton import Skeleton
from puppet.view.mesh import Mesh, character_mesh, rest_world

HEAD = DeformSpec(
    name="head_squash", joint="head", size=(0.26, 0.25, 0.3), preset="squash",
    center=(0.0, 0.1, 0.02), anchor="start",
)  # fmt: skip


@pytest.fixture(scope="module")
def mesh(skeleton: Skeleton) -> Mesh:
    return character_mesh(skeleton, 3)


def _deformer(mesh: Mesh, skeleton: Skeleton, *specs: DeformSpec) -> MeshDeformer:
    return MeshDeformer(
        mesh.positions, mesh.normals, DeformSection(specs), rest_world(skeleton), skeleton.index
    )


def test_rest_amount_leaves_the_bind_pose_alone(mesh: Mesh, skeleton: Skeleton) -> None:
    d = _deformer(mesh, skeleton, HEAD)
    pos, nrm = d.apply(d.rest_amounts)
    np.testing.assert_allclose(pos, mesh.positions, atol=1e-6)
    np.testing.assert_allclose(nrm, mesh.normals, atol=1e-5)


def test_a_squash_makes_the_head_lower_and_wider_and_nothing_else_moves(
    mesh: Mesh, skeleton: Skeleton
) -> None:
    d = _deformer(mesh, skeleton, HEAD)
    inside = d.bound[0].index
    assert len(inside) > 100
    pos, _ = d.apply([0.6])
    moved = np.flatnonzero(np.any(np.abs(pos - mesh.positions) > 1e-6, axis=1))
    assert set(moved) <= set(inside)
    rest, now = mesh.positions[inside], pos[inside]
    assert now[:, 1].max() < rest[:, 1].max() - 0.05  # the top comes down
    width = lambda p: np.ptp(p[:, 0])  # noqa: E731
    assert width(now) == pytest.approx(width(rest) / np.sqrt(0.6), rel=0.1)
    # The box's bottom stays: the neck is not torn off.
    bottom = HEAD.center[1] - HEAD.size[1] / 2 + rest_world(skeleton)[skeleton.index["head"], 1, 3]
    low = inside[mesh.positions[inside, 1] < bottom + 0.01]
    np.testing.assert_allclose(pos[low], mesh.positions[low], atol=0.01)


def test_normals_follow_the_lattice_jacobian(mesh: Mesh, skeleton: Skeleton) -> None:
    """A squash along y is affine inside the box: normals map by the inverse transpose."""
    centered = DeformSpec(**{**HEAD.__dict__, "anchor": "center"})
    d = _deformer(mesh, skeleton, centered)
    inside = d.bound[0].index
    _, nrm = d.apply([0.5])
    expect = mesh.normals[inside].astype(float) * np.array([np.sqrt(0.5), 1 / 0.5, np.sqrt(0.5)])
    expect /= np.linalg.norm(expect, axis=1, keepdims=True)
    np.testing.assert_allclose(nrm[inside], expect, atol=1e-5)


def test_amounts_are_read_from_the_ticks_targets_by_name(mesh: Mesh, skeleton: Skeleton) -> None:
    d = _deformer(mesh, skeleton, HEAD)
    slots = d.slots(("head.x", "deform.head_squash.amount"))
    assert d.amounts(np.array([0.3, 0.7]), slots)[0] == 0.7
    assert d.amounts(None, slots)[0] == 1.0
    assert d.amounts(np.array([0.3, np.nan]), slots)[0] == 1.0
    assert d.amounts(np.array([0.7]), d.slots(("other",)))[0] == 1.0  # not bound: rest


def test_deform_time_per_frame_is_small(mesh: Mesh, skeleton: Skeleton) -> None:
    d = _deformer(mesh, skeleton, HEAD)
    d.apply([0.9])
    t0 = time.perf_counter()
    for k in range(50):
        d.apply([0.8 + 0.004 * k])
    per_frame = (time.perf_counter() - t0) / 50
    assert per_frame < 5e-3, per_frame  # generous: a shared 2-core VM

"""Forward kinematics, vectorised over all joints with numpy.

Every rotation dof becomes a matrix in one batched Rodrigues step; each joint
multiplies at most three of them (identity-padded slots); world matrices are
composed one tree level at a time, so the Python work is O(depth), not O(joints).
"""

from __future__ import annotations

import numpy as np

from puppet.rig.pose import Pose
from puppet.rig.skeleton import DofKind, Skeleton


def _cross_matrix(axis: np.ndarray) -> np.ndarray:
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


class ForwardKinematics:
    """Precomputed FK for one skeleton; ``compute(pose)`` fills ``pose.world``."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        rot = np.flatnonzero(skeleton.dof_kind == DofKind.ROTATION)
        trans = np.flatnonzero(skeleton.dof_kind == DofKind.TRANSLATION)
        self._rot = rot
        n_rot = len(rot)
        k = np.array([_cross_matrix(skeleton.dof_axis[d]) for d in rot]).reshape(n_rot, 3, 3)
        # Rodrigues: R = I + sin θ·K + (1 − cos θ)·K², as (n, 9) rows for few, wide numpy calls.
        self._k = k.reshape(n_rot, 9)
        self._k2 = np.einsum("nij,njk->nik", k, k).reshape(n_rot, 9)
        self._eye9 = np.tile(np.eye(3).reshape(9), (n_rot, 1))
        self._tmp9 = np.empty((n_rot, 9))
        # Slot table: joint j's s-th rotation is rotation-dof index slots[j, s]
        # (n_rot means identity).
        slots = np.full((skeleton.n_joints, 3), n_rot, dtype=np.intp)
        fill = np.zeros(skeleton.n_joints, dtype=np.intp)
        for r, d in enumerate(rot):
            j = skeleton.dof_joint[d]
            slots[j, fill[j]] = r
            fill[j] += 1
        self._slots = slots
        self._n_slots = int(fill.max(initial=0))
        self._rmat = np.empty((n_rot + 1, 9))
        self._rmat[n_rot] = np.eye(3).reshape(9)
        self._rmat3 = self._rmat.reshape(n_rot + 1, 3, 3)
        # Translation: local position = offset + A @ q[trans].
        self._trans = trans
        self._tjoint = skeleton.dof_joint[trans]
        self._taxis = skeleton.dof_axis[trans]
        # Joints are stored level by level (parents first), so each tree level is a
        # contiguous slice and world matrices are written in place, level by level.
        self._levels = []
        for lvl in skeleton.levels[1:]:
            a, b = int(lvl[0]), int(lvl[-1]) + 1
            assert np.array_equal(lvl, np.arange(a, b)), "joints must be stored level by level"
            self._levels.append((slice(a, b), skeleton.parents[lvl]))
        self._root = skeleton.levels[0] if skeleton.levels else np.zeros(0, dtype=np.intp)

    def local(self, q: np.ndarray, out: np.ndarray) -> None:
        """Local 4×4 matrices of every joint into ``out`` (n_joints, 4, 4)."""
        n_rot = len(self._rot)
        theta = q[self._rot]
        rm = self._rmat[:n_rot]
        np.multiply(self._k, np.sin(theta)[:, None], out=rm)
        np.multiply(self._k2, (1.0 - np.cos(theta))[:, None], out=self._tmp9)
        rm += self._tmp9
        rm += self._eye9
        slots = self._slots
        rm3 = self._rmat3
        if self._n_slots == 0:
            r = np.broadcast_to(np.eye(3), (len(slots), 3, 3))
        else:
            r = rm3[slots[:, 0]]
            for k in range(1, self._n_slots):
                r = np.matmul(r, rm3[slots[:, k]])
        out[:, :3, :3] = r
        out[:, :3, 3] = self.skeleton.offsets
        if len(self._trans):
            np.add.at(out[:, :3, 3], self._tjoint, self._taxis * q[self._trans, None])

    def compute(self, pose: Pose) -> None:
        """FK: ``pose.q`` → ``pose.local`` and ``pose.world``."""
        self.local(pose.q, pose.local)
        world = pose.world
        world[self._root] = pose.local[self._root]
        local = pose.local
        for lvl, parents in self._levels:
            np.matmul(world[parents], local[lvl], out=world[lvl])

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
        self._k = np.array([_cross_matrix(skeleton.dof_axis[d]) for d in rot]).reshape(n_rot, 3, 3)
        self._k2 = np.einsum("nij,njk->nik", self._k, self._k)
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
        self._rmat = np.empty((n_rot + 1, 3, 3))
        self._rmat[n_rot] = np.eye(3)
        # Translation: local position = offset + A @ q[trans].
        self._trans = trans
        self._tjoint = skeleton.dof_joint[trans]
        self._taxis = skeleton.dof_axis[trans]
        self._levels = [(lvl, skeleton.parents[lvl]) for lvl in skeleton.levels[1:]]
        self._root = skeleton.levels[0] if skeleton.levels else np.zeros(0, dtype=np.intp)

    def local(self, q: np.ndarray, out: np.ndarray) -> None:
        """Local 4×4 matrices of every joint into ``out`` (n_joints, 4, 4)."""
        n_rot = len(self._rot)
        theta = q[self._rot]
        s = np.sin(theta)[:, None, None]
        c = (1.0 - np.cos(theta))[:, None, None]
        rm = self._rmat
        rm[:n_rot] = self._k * s
        rm[:n_rot] += self._k2 * c
        rm[:n_rot, 0, 0] += 1.0
        rm[:n_rot, 1, 1] += 1.0
        rm[:n_rot, 2, 2] += 1.0
        slots = self._slots
        if self._n_slots == 0:
            r = np.broadcast_to(np.eye(3), (len(slots), 3, 3))
        else:
            r = rm[slots[:, 0]]
            for k in range(1, self._n_slots):
                r = np.matmul(r, rm[slots[:, k]])
        out[:, :3, :3] = r
        out[:, :3, 3] = self.skeleton.offsets
        if len(self._trans):
            np.add.at(out[:, :3, 3], self._tjoint, self._taxis * q[self._trans, None])

    def compute(self, pose: Pose) -> None:
        """FK: ``pose.q`` → ``pose.local`` and ``pose.world``."""
        self.local(pose.q, pose.local)
        world = pose.world
        world[self._root] = pose.local[self._root]
        for lvl, parents in self._levels:
            world[lvl] = np.matmul(world[parents], pose.local[lvl])

"""Forward kinematics, vectorised over all joints with numpy.

At these sizes (tens of joints) every numpy call costs more than its
arithmetic, so FK is arranged as a handful of wide calls:

* every rotation dof becomes a matrix in a few elementwise calls over all
  dofs at once (Rodrigues, ``R = (I + K²) + sin θ·K − cos θ·K²``);
* each joint multiplies at most three of them (identity-padded slots);
* world matrices are composed by pointer jumping: in round k every joint
  multiplies in the product of its 2^k nearest ancestors, so a tree of depth D
  takes ⌈log₂(D + 1)⌉ rounds of two calls each instead of one round per level.
"""

from __future__ import annotations

import numpy as np

from puppet.rig.pose import Pose
from puppet.rig.skeleton import DofKind, Skeleton


def _cross_matrix(axis: np.ndarray) -> np.ndarray:
    x, y, z = axis
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def jump_tables(parents: np.ndarray) -> list[np.ndarray]:
    """Ancestor tables for pointer jumping: table k maps a joint to its 2^k-th ancestor.

    ``n`` (one past the last joint) stands for "above the root" and maps to
    itself; tables stop once every joint maps there.
    """
    n = len(parents)
    up = np.append(np.where(parents < 0, n, parents), n).astype(np.intp)
    tables = []
    while np.any(up[:n] != n):
        tables.append(up[:n].copy())
        up = up[up]
    return tables


class ForwardKinematics:
    """Precomputed FK for one skeleton; ``compute(pose)`` fills ``pose.world``."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        n = skeleton.n_joints
        rot = np.flatnonzero(skeleton.dof_kind == DofKind.ROTATION)
        trans = np.flatnonzero(skeleton.dof_kind == DofKind.TRANSLATION)
        self._rot = rot
        n_rot = len(rot)
        k = np.array([_cross_matrix(skeleton.dof_axis[d]) for d in rot]).reshape(n_rot, 3, 3)
        k2 = np.einsum("nij,njk->nik", k, k)
        # Rodrigues: R = (I + K²) + sin θ·K − cos θ·K², as (n, 9) rows: a few wide
        # elementwise calls (a stacked matmul costs a BLAS call per dof).
        self._a = (np.eye(3) + k2).reshape(n_rot, 9)
        self._k = k.reshape(n_rot, 9)
        self._k2 = k2.reshape(n_rot, 9)
        self._theta = np.empty(n_rot)
        self._sin = np.empty((n_rot, 1))
        self._cos = np.empty((n_rot, 1))
        self._tmp9 = np.empty((n_rot, 9))
        # Slot table: joint j's s-th rotation is rotation-dof index slots[s, j]
        # (n_rot means identity).
        slots = np.full((n, 3), n_rot, dtype=np.intp)
        fill = np.zeros(n, dtype=np.intp)
        for r, d in enumerate(rot):
            j = skeleton.dof_joint[d]
            slots[j, fill[j]] = r
            fill[j] += 1
        self._n_slots = int(fill.max(initial=0))
        # Stored slot-major so each slot's gathered matrices are contiguous: a
        # stacked matmul on strided operands leaves BLAS for a much slower loop.
        self._slots = np.ascontiguousarray(slots[:, : max(self._n_slots, 1)].T)
        self._rmat = np.empty((n_rot + 1, 9))
        self._rmat[n_rot] = np.eye(3).reshape(9)
        self._rmat3 = self._rmat.reshape(n_rot + 1, 3, 3)
        self._pair = np.empty((n, 3, 3))
        # Translation: joint tj's local position = offset + (A @ q[trans]) for the
        # joints that have translation dofs.
        self._trans = trans
        self._tjoints = np.unique(skeleton.dof_joint[trans])
        self._toffset = skeleton.offsets[self._tjoints].copy()
        a = np.zeros((len(self._tjoints), 3, len(trans)))
        for c, d in enumerate(trans):
            row = int(np.searchsorted(self._tjoints, skeleton.dof_joint[d]))
            a[row, :, c] = skeleton.dof_axis[d]
        self._tmatrix = a.reshape(3 * len(self._tjoints), len(trans))
        # Pointer jumping works on (n + 1) matrices: the last one is the identity
        # "above the root". Two buffers alternate between rounds; the last round
        # writes into the pose. Offsets and bottom rows never change: set once.
        self._jumps = jump_tables(skeleton.parents)
        self._ext = np.tile(np.eye(4), (n + 1, 1, 1))
        self._ext[:n, :3, 3] = skeleton.offsets
        self._scratch = (np.tile(np.eye(4), (n + 1, 1, 1)), np.tile(np.eye(4), (n + 1, 1, 1)))

    def _rotations(self, q: np.ndarray, out: np.ndarray) -> None:
        """Each joint's local rotation (its dofs' matrices multiplied in order) into ``out``."""
        if self._n_slots == 0:
            out[...] = np.eye(3)
            return
        np.take(q, self._rot, out=self._theta)
        np.sin(self._theta, out=self._sin[:, 0])
        np.cos(self._theta, out=self._cos[:, 0])
        rm = self._rmat[:-1]
        np.multiply(self._k, self._sin, out=rm)
        np.multiply(self._k2, self._cos, out=self._tmp9)
        rm -= self._tmp9
        rm += self._a
        g = self._rmat3[self._slots]  # (slots, n, 3, 3)
        if self._n_slots == 1:
            out[...] = g[0]
            return
        pair = self._pair
        np.matmul(g[0], g[1], out=pair)
        if self._n_slots == 3:
            np.matmul(pair, g[2], out=g[0])
            pair = g[0]
        out[...] = pair

    def _translations(self, q: np.ndarray, out: np.ndarray) -> None:
        """Local positions of the joints with translation dofs into ``out[tj, :3, 3]``."""
        moved = self._toffset + (self._tmatrix @ q[self._trans]).reshape(-1, 3)
        out[self._tjoints, :3, 3] = moved

    def local(self, q: np.ndarray, out: np.ndarray) -> None:
        """Local 4×4 matrices of every joint into ``out`` (n_joints, 4, 4)."""
        self._rotations(q, out[:, :3, :3])
        out[:, :3, 3] = self.skeleton.offsets
        if len(self._trans):
            self._translations(q, out)

    def compute(self, pose: Pose) -> None:
        """FK: ``pose.q`` → ``pose.local`` and ``pose.world``."""
        ext = self._ext
        n = len(ext) - 1
        q = pose.q
        self._rotations(q, ext[:n, :3, :3])
        if len(self._trans):
            self._translations(q, ext)
        np.copyto(pose.local, ext[:n])
        jumps = self._jumps
        if not jumps:  # roots only
            np.copyto(pose.world, ext[:n])
            return
        # ``ext`` keeps the locals (its offsets are written once), so rounds
        # alternate between two scratch buffers; the last one writes the pose.
        src = ext
        last = len(jumps) - 1
        for k, up in enumerate(jumps):
            dst = pose.world if k == last else self._scratch[k % 2]
            np.matmul(src[up], src[:n], out=dst[:n])
            src = dst

"""Forward kinematics, vectorised over all joints with numpy.

At these sizes (tens of joints) every numpy call costs more than its
arithmetic, so FK is arranged as a handful of wide calls:

* every rotation dof's matrix is gathered from one vector of 0, 1 and the
  dofs' sines and cosines (only rotations about other than ±x, ±y, ±z need
  arithmetic, Rodrigues);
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


def _principal(axis: np.ndarray) -> tuple[int, float] | None:
    """(axis index, sign) when ``axis`` is ±x, ±y or ±z, else None."""
    nonzero = np.flatnonzero(axis)
    if len(nonzero) == 1 and abs(axis[nonzero[0]]) == 1.0:
        a = int(nonzero[0])
        return a, float(axis[a])
    return None


class ForwardKinematics:
    """Precomputed FK for one skeleton; ``compute(pose)`` fills ``pose.world``."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        n = skeleton.n_joints
        rot = np.flatnonzero(skeleton.dof_kind == DofKind.ROTATION)
        trans = np.flatnonzero(skeleton.dof_kind == DofKind.TRANSLATION)
        self._rot = rot
        n_rot = len(rot)
        # Every rotation entry is read from one vector,
        #   [0, 1, sin θ (n_rot), cos θ (n_rot), −sin θ (n_rot), general-axis matrices],
        # so a rotation about ±x, ±y or ±z costs no arithmetic at all: one gather
        # builds all of them. Other axes use Rodrigues, R = (I + K²) + sin θ·K − cos θ·K².
        zero, one = 0, 1
        sin0, cos0, nsin0 = 2, 2 + n_rot, 2 + 2 * n_rot
        general: list[int] = []
        entries: list[list[int]] = []
        for r, d in enumerate(rot):
            pa = _principal(skeleton.dof_axis[d])
            if pa is None:
                base = 2 + 3 * n_rot + 9 * len(general)
                general.append(r)
                entries.append(list(range(base, base + 9)))
                continue
            a, sign = pa
            s_pos, s_neg = (sin0 + r, nsin0 + r) if sign > 0 else (nsin0 + r, sin0 + r)
            c = cos0 + r
            m = [[one, zero, zero], [zero, one, zero], [zero, zero, one]]
            b, e = (a + 1) % 3, (a + 2) % 3  # R_a: the (b, e) block is (cos, −sin; sin, cos)
            m[b][b], m[b][e], m[e][b], m[e][e] = c, s_neg, s_pos, c
            entries.append([m[i][j] for i in range(3) for j in range(3)])
        identity = [one, zero, zero, zero, one, zero, zero, zero, one]
        self._general = np.array(general, dtype=np.intp)
        k = np.array([_cross_matrix(skeleton.dof_axis[rot[r]]) for r in general]).reshape(-1, 3, 3)
        k2 = np.einsum("nij,njk->nik", k, k)
        self._a = (np.eye(3) + k2).reshape(-1, 9)
        self._k = k.reshape(-1, 9)
        self._k2 = k2.reshape(-1, 9)
        self._tmp9 = np.empty((len(general), 9))
        self._trig = np.zeros(2 + 3 * n_rot + 9 * len(general))
        self._trig[one] = 1.0
        self._theta = np.empty(n_rot)
        # Slot table: entry indices of joint j's s-th rotation matrix at [s, j]
        # (the identity for unused slots), slot-major so that each slot's
        # matrices are contiguous: a stacked matmul on strided operands leaves
        # BLAS for a much slower loop.
        per_joint: list[list[list[int]]] = [[] for _ in range(n)]
        for r, d in enumerate(rot):
            per_joint[int(skeleton.dof_joint[d])].append(entries[r])
        self._n_slots = max((len(m) for m in per_joint), default=0)
        table = np.empty((max(self._n_slots, 1), n, 9), dtype=np.intp)
        for j, mats in enumerate(per_joint):
            for s in range(table.shape[0]):
                table[s, j] = mats[s] if s < len(mats) else identity
        self._table = table
        self._pair = np.empty((n, 3, 3))
        # Translation: joint tj's local position = offset + (A @ q[trans]) for the
        # joints that have translation dofs.
        self._trans = trans
        self._tjoints = np.unique(skeleton.dof_joint[trans])
        self._toffset = skeleton.offsets[self._tjoints].copy()
        tmatrix = np.zeros((len(self._tjoints), 3, len(trans)))
        for col, d in enumerate(trans):
            row = int(np.searchsorted(self._tjoints, skeleton.dof_joint[d]))
            tmatrix[row, :, col] = skeleton.dof_axis[d]
        self._tmatrix = tmatrix.reshape(3 * len(self._tjoints), len(trans))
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
        n_rot = len(self._rot)
        theta, trig = self._theta, self._trig
        np.take(q, self._rot, out=theta)
        sin, cos = trig[2 : 2 + n_rot], trig[2 + n_rot : 2 + 2 * n_rot]
        np.sin(theta, out=sin)
        np.cos(theta, out=cos)
        np.negative(sin, out=trig[2 + 2 * n_rot : 2 + 3 * n_rot])
        if len(self._general):
            rm = trig[2 + 3 * n_rot :].reshape(-1, 9)
            np.multiply(self._k, sin[self._general, None], out=rm)
            np.multiply(self._k2, cos[self._general, None], out=self._tmp9)
            rm -= self._tmp9
            rm += self._a
        g = trig[self._table].reshape(len(self._table), -1, 3, 3)  # (slots, n, 3, 3)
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

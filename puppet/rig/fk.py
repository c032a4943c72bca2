"""Forward kinematics, vectorised over all joints with numpy.

At these sizes (tens of joints) every numpy call costs more than its
arithmetic, so FK is arranged as a handful of wide calls:

* every rotation dof's matrix is gathered from one vector of 0, 1 and the
  dofs' sines and cosines (only rotations about other than ±x, ±y, ±z need
  arithmetic, Rodrigues);
* each joint's product of its (at most three) dof matrices is expanded at
  construction into sums of products of those entries, so a tick gathers the
  factors and multiplies and adds them elementwise (no stacked 3×3 matmuls);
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


def principal_axis(axis: np.ndarray) -> tuple[int, float] | None:
    """(axis index, sign) when ``axis`` is ±x, ±y or ±z, else None."""
    nonzero = np.flatnonzero(axis)
    if len(nonzero) == 1 and abs(axis[nonzero[0]]) == 1.0:
        a = int(nonzero[0])
        return a, float(axis[a])
    return None


def _expand(mats: list[list[int]], zero: int, one: int) -> list[list[tuple[int, ...]]]:
    """The product of 3×3 matrices (row-major entry indices) as, per entry, its
    terms: tuples of entry indices to multiply (zeros dropped, ones left out)."""
    cur: list[list[tuple[int, ...]]] = [[()] if i % 4 == 0 else [] for i in range(9)]
    for m in mats:
        cur = [
            [t + ((m[3 * j + k],) if m[3 * j + k] != one else ()) for j in range(3)
             for t in cur[3 * i + j] if m[3 * j + k] != zero]
            for i in range(3) for k in range(3)
        ]  # fmt: skip
    return cur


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
            pa = principal_axis(skeleton.dof_axis[d])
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
        self._general = np.array(general, dtype=np.intp)
        k = np.array([_cross_matrix(skeleton.dof_axis[rot[r]]) for r in general]).reshape(-1, 3, 3)
        k2 = np.einsum("nij,njk->nik", k, k)
        self._a = (np.eye(3) + k2).reshape(-1, 9)
        self._k = k.reshape(-1, 9)
        self._k2 = k2.reshape(-1, 9)
        self._tmp9 = np.empty((len(general), 9))
        # Each joint's local 4×4 is read from one vector,
        #   [0, 1, sin θ, cos θ, −sin θ, general-axis matrices, local positions (3n)],
        # its rotation being the product of its dofs' matrices. Their entries are
        # such values, so the product is expanded here into sums of products: per
        # entry at most ``n_terms`` terms of ``n_factors`` factors (Euler angles
        # about principal axes: 2 of 3). A tick gathers the factors, multiplies
        # and adds them: a few wide elementwise calls write every local matrix,
        # contiguous, instead of stacked 3×3 matmuls and strided copies.
        pos0 = 2 + 3 * n_rot + 9 * len(general)
        self._trig = np.zeros(pos0 + 3 * n)
        self._trig[one] = 1.0
        self._positions = self._trig[pos0:].reshape(n, 3)
        self._positions[...] = skeleton.offsets
        if len(rot) and rot[-1] - rot[0] + 1 == len(rot):  # a run of q: a view, no gather
            self._theta_slice: slice | None = slice(int(rot[0]), int(rot[-1]) + 1)
        else:
            self._theta_slice = None
        self._theta = np.empty(n_rot)
        per_joint: list[list[list[int]]] = [[] for _ in range(n)]
        for r, d in enumerate(rot):
            per_joint[int(skeleton.dof_joint[d])].append(entries[r])
        expanded: list[list[list[tuple[int, ...]]]] = []
        for j, mats in enumerate(per_joint):
            r3 = _expand(mats, zero, one)
            expanded.append(
                [*r3[0:3], [(pos0 + 3 * j,)], *r3[3:6], [(pos0 + 3 * j + 1,)],
                 *r3[6:9], [(pos0 + 3 * j + 2,)], [], [], [], [()]]
            )  # fmt: skip
        terms = [t for joint in expanded for entry in joint for t in entry]
        n_factors = max((len(t) for t in terms), default=1) or 1
        n_terms = max((len(entry) for joint in expanded for entry in joint), default=1)
        table = np.full((n_factors, n_terms, n, 16), one, dtype=np.intp)
        for j, joint in enumerate(expanded):
            for e, entry in enumerate(joint):
                table[0, len(entry) :, j, e] = zero  # padding terms are 0
                for t, term in enumerate(entry):
                    table[: len(term), t, j, e] = term
        self._table = table
        self._terms = np.empty((n_terms, n, 16))
        self._prod = np.empty((n, 16))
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
        # writes into the pose.
        self._jumps = jump_tables(skeleton.parents)
        self._ext = np.tile(np.eye(4), (n + 1, 1, 1))
        self._scratch = (np.tile(np.eye(4), (n + 1, 1, 1)), np.tile(np.eye(4), (n + 1, 1, 1)))
        self._gathered = np.empty((n, 4, 4))

    def local(self, q: np.ndarray, out: np.ndarray) -> None:
        """Local 4×4 matrices of every joint into ``out`` (n_joints, 4, 4)."""
        if out.flags.c_contiguous:
            self._local(q, out.reshape(-1, 16))
        else:
            self._local(q, self._prod)
            out[...] = self._prod.reshape(out.shape)

    def _local(self, q: np.ndarray, flat: np.ndarray) -> None:
        """Local matrices into ``flat`` (n_joints, 16), contiguous."""
        trig = self._trig
        n_rot = len(self._rot)
        if n_rot:
            sl = self._theta_slice
            theta = q[sl] if sl is not None else q.take(self._rot, None, self._theta)
            sin, cos = trig[2 : 2 + n_rot], trig[2 + n_rot : 2 + 2 * n_rot]
            np.sin(theta, out=sin)
            np.cos(theta, out=cos)
            np.negative(sin, out=trig[2 + 2 * n_rot : 2 + 3 * n_rot])
            if len(self._general):
                rm = trig[2 + 3 * n_rot : 2 + 3 * n_rot + 9 * len(self._general)].reshape(-1, 9)
                np.multiply(self._k, sin[self._general, None], out=rm)
                np.multiply(self._k2, cos[self._general, None], out=self._tmp9)
                rm -= self._tmp9
                rm += self._a
        if len(self._trans):
            moved = self._toffset + (self._tmatrix @ q[self._trans]).reshape(-1, 3)
            self._positions[self._tjoints] = moved
        g = trig[self._table]  # (factors, terms, n, 16)
        n_factors, n_terms = g.shape[0], g.shape[1]
        if n_factors == 1:
            terms = g[0]
        elif n_terms == 1:
            prod = g[0, 0]
            for f in range(1, n_factors - 1):
                prod = np.multiply(prod, g[f, 0], out=self._terms[0])
            np.multiply(prod, g[-1, 0], out=flat)
            return
        else:
            terms = g[0]
            for f in range(1, n_factors):
                terms = np.multiply(terms, g[f], out=self._terms)
        if n_terms == 1:
            np.copyto(flat, terms[0])
            return
        np.add(terms[0], terms[1], out=flat)
        for t in range(2, n_terms):
            flat += terms[t]

    def compute(self, pose: Pose) -> None:
        """FK: ``pose.q`` → ``pose.world``."""
        ext = self._ext
        n = len(ext) - 1
        q = pose.q
        self._local(q, ext[:n].reshape(n, 16))
        jumps = self._jumps
        if not jumps:  # roots only
            np.copyto(pose.world, ext[:n])
            return
        # ``ext`` keeps the locals, so rounds
        # alternate between two scratch buffers; the last one writes the pose.
        # ndarray.take into a buffer gathers the ancestors faster than src[up].
        src = ext
        last = len(jumps) - 1
        gathered = self._gathered
        for k, up in enumerate(jumps):
            dst = pose.world if k == last else self._scratch[k % 2]
            src.take(up, 0, gathered)
            np.matmul(gathered, src[:n], out=dst[:n])
            src = dst

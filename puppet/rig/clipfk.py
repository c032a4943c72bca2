"""Forward kinematics of a whole clip at once: ``q (frames, dofs)`` → world rotations and positions.

:class:`puppet.rig.fk.ForwardKinematics` solves one pose per tick; offline
work (retargeting, contact detection) wants every frame, so here each joint
level is one stacked matmul over all frames. Same conventions: a joint's
local transform is ``T(offset) · T(translation dofs) · R(rotation dofs)``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from puppet.anim import rotbatch
from puppet.rig.skeleton import DofKind, Skeleton

Array = npt.NDArray[np.float64]


class ClipKinematics:
    """Precomputed per-skeleton tables for :meth:`local_rotations` and :meth:`world`."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        n = skeleton.n_joints
        # Rotation dofs by their position inside their joint (0, 1, 2): one Rodrigues
        # call per position covers every joint.
        rot_dofs: list[list[int]] = [[] for _ in range(n)]
        trans_dofs: list[int] = []
        for d in range(skeleton.n_dofs):
            if skeleton.dof_kind[d] == DofKind.ROTATION:
                rot_dofs[int(skeleton.dof_joint[d])].append(d)
            else:
                trans_dofs.append(d)
        self.rot_dofs = tuple(tuple(r) for r in rot_dofs)
        # Joints grouped by the signature of their rotation dofs: ((axis 0/1/2, sign), …)
        # when every axis is ±x, ±y or ±z (a ball, a principal hinge); their matrices
        # are written entry by entry over all frames (column mixing, no matmul).
        # Joints with a general-axis hinge go through Rodrigues.
        groups: dict[tuple[tuple[int, float], ...], list[int]] = {}
        general: list[int] = []
        for j in range(n):
            sig = []
            for d in rot_dofs[j]:
                axis = skeleton.dof_axis[d]
                nz = np.flatnonzero(axis)
                if len(nz) != 1 or abs(axis[nz[0]]) != 1.0:
                    break
                sig.append((int(nz[0]), float(axis[nz[0]])))
            else:
                if sig:
                    groups.setdefault(tuple(sig), []).append(j)
                continue
            general.append(j)
        self._groups = [
            (
                np.array(js, dtype=np.intp),
                np.array([rot_dofs[j] for j in js], dtype=np.intp),  # (k, len(sig))
                sig,
            )
            for sig, js in groups.items()
        ]
        self._general = [
            (j, np.array(rot_dofs[j], dtype=np.intp), skeleton.dof_axis[list(rot_dofs[j])])
            for j in general
        ]
        self._trans = np.array(trans_dofs, dtype=np.intp)
        self._trans_joint = skeleton.dof_joint[self._trans]
        self._trans_axis = skeleton.dof_axis[self._trans]

    def local_rotations(self, q: Array) -> Array:
        """Entries first, ``(3, 3, joints, frames)``: each joint's product of its rotation dofs.

        Entry ``[i, j]`` of every joint and frame is one array, so products are
        elementwise over long rows (:func:`puppet.anim.rotbatch.soa_mul`).
        """
        f, n = len(q), self.skeleton.n_joints
        out = np.zeros((3, 3, n, f))
        for i in range(3):
            out[i, i] = 1.0
        qt = np.ascontiguousarray(q.T)  # (dofs, frames)
        for joints, dofs, sig in self._groups:
            theta = qt[dofs]  # (k, len(sig), frames)
            m: list[list[Any]] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
            for i, (axis, sign) in enumerate(sig):
                t = theta[:, i]
                c, s = np.cos(t), np.sin(t) * sign
                b, e = (axis + 1) % 3, (axis + 2) % 3
                ns = -s
                for row in m:  # M · R_axis: columns b and e mix
                    rb, re = row[b], row[e]
                    row[b] = _mix(rb, c, re, s)
                    row[e] = _mix(re, c, rb, ns)
            for r, row in enumerate(m):
                for c_, v in enumerate(row):
                    out[r, c_, joints] = v
        for j, dofs, axes in self._general:
            out[:, :, j] = rotbatch.to_soa(self.joint_rotation(dofs, axes, q))
        return out

    @staticmethod
    def joint_rotation(dofs: npt.NDArray[np.intp], axes: Array, q: Array) -> Array:
        """``(frames, 3, 3)``: the product of rotations about ``axes`` by ``q[:, dofs]``."""
        r = rotbatch.axis_angle(axes[0], q[:, dofs[0]])
        for d, axis in zip(dofs[1:], axes[1:]):
            r = r @ rotbatch.axis_angle(axis, q[:, d])
        return r

    def local_positions(self, q: Array) -> Array:
        """``(3, joints, frames)``: offsets plus translation dofs."""
        out = np.empty((3, self.skeleton.n_joints, len(q)))
        out[...] = self.skeleton.offsets.T[:, :, None]
        for k, j in enumerate(self._trans_joint):  # a joint may have several
            out[:, j] += self._trans_axis[k][:, None] * q[:, self._trans[k]]
        return out

    def world_soa(self, q: Array) -> tuple[Array, Array]:
        """World rotations ``(3, 3, joints, frames)`` and positions ``(3, joints, frames)``."""
        q = np.asarray(q, dtype=float).reshape(-1, self.skeleton.n_dofs)
        rot = self.local_rotations(q)
        pos = self.local_positions(q)
        parents = self.skeleton.parents
        for level in self.skeleton.levels[1:]:
            up = parents[level]
            r_up = rot[:, :, up]
            pos[:, level] = pos[:, up] + rotbatch.soa_apply(r_up, pos[:, level])
            rot[:, :, level] = rotbatch.soa_mul(r_up, rot[:, :, level])
        return rot, pos

    def world(self, q: Array) -> tuple[Array, Array]:
        """World rotations ``(frames, joints, 3, 3)`` and positions ``(frames, joints, 3)``
        (views of :meth:`world_soa`'s arrays)."""
        rot, pos = self.world_soa(q)
        return np.moveaxis(rot, (0, 1, 2, 3), (2, 3, 1, 0)), np.moveaxis(pos, (0, 1, 2), (2, 1, 0))


def _mix(x: Any, c: Array, y: Any, s: Array) -> Any:
    """``x·c + y·s`` where ``x`` and ``y`` may be the plain numbers 0 and 1 (identity
    entries not yet touched): those terms cost nothing."""
    terms = []
    for v, w in ((x, c), (y, s)):
        if isinstance(v, float):
            if v == 0.0:
                continue
            terms.append(w if v == 1.0 else v * w)
        else:
            terms.append(v * w)
    if not terms:
        return 0.0
    return terms[0] if len(terms) == 1 else terms[0] + terms[1]

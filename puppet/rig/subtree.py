"""Forward kinematics of some joints and everything below them, in plain floats.

The dynamics stage moves only its chains, so only their subtrees need FK
again after it. Compiled (``PUPPET_COMPILE=1``), this loop over those joints
costs less than one pass of :class:`~puppet.rig.fk.ForwardKinematics`, whose
numpy calls cost the same however few joints changed (it serves
``dynamics_us_per_tick``); from source it is far slower, and the pure build
keeps the full pass. Tested equal to ``ForwardKinematics``.

Matrices cross to and from numpy as 3×4 rows (rotation rows with the
translation last): ``[r00, r01, r02, t0, r10, r11, r12, t1, r20, r21, r22, t2]``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from puppet.rig.fk import principal_axis
from puppet.rig.skeleton import DofKind, Skeleton


class Frame:
    """A joint's world matrix: rotation rows and translation (unboxed when compiled)."""

    def __init__(self) -> None:
        self.r00, self.r01, self.r02, self.tx = 1.0, 0.0, 0.0, 0.0
        self.r10, self.r11, self.r12, self.ty = 0.0, 1.0, 0.0, 0.0
        self.r20, self.r21, self.r22, self.tz = 0.0, 0.0, 1.0, 0.0

    def read(self, rows: list[float], o: int) -> None:
        """From the 3×4 rows at ``rows[o:o + 12]``."""
        self.r00, self.r01, self.r02, self.tx = rows[o], rows[o + 1], rows[o + 2], rows[o + 3]
        self.r10, self.r11, self.r12, self.ty = rows[o + 4], rows[o + 5], rows[o + 6], rows[o + 7]
        self.r20, self.r21, self.r22, self.tz = rows[o + 8], rows[o + 9], rows[o + 10], rows[o + 11]


class Frames:
    """The world matrices of joints read from the pose: ``read`` takes them as 3×4 rows,
    in the order of :attr:`joints` (whoever needs one appends its joint once)."""

    def __init__(self) -> None:
        self.joints: list[int] = []
        self.frames: list[Frame] = []

    def frame(self, joint: int) -> Frame:
        if joint not in self.joints:
            self.joints.append(joint)
            self.frames.append(Frame())
        return self.frames[self.joints.index(joint)]

    def read(self, rows: list[float]) -> None:
        for s, frame in enumerate(self.frames):
            frame.read(rows, 12 * s)


class _Dof:
    """One dof of a joint: a rotation about ``axis`` or a translation along it."""

    def __init__(self, index: int, rotation: bool, axis: np.ndarray) -> None:
        self.index = index
        self.rotation = rotation
        self.ax, self.ay, self.az = float(axis[0]), float(axis[1]), float(axis[2])
        # ±x, ±y, ±z: the matrix is read off cos and ±sin, as ForwardKinematics does
        pa = principal_axis(axis)
        self.principal = -1 if pa is None else pa[0]
        self.sign = 1.0 if pa is None else pa[1]


class _Joint:
    def __init__(self, parent: Frame, offset: Sequence[float], dofs: list[_Dof]) -> None:
        self.parent = parent
        self.ox, self.oy, self.oz = float(offset[0]), float(offset[1]), float(offset[2])
        self.dofs = dofs
        self.frame = Frame()


class SubtreeFK:
    """FK of ``roots`` and their descendants (:attr:`joints`, parents first).

    ``compute(q)`` reads every dof value from ``q`` (the whole pose, a list)
    and the world matrices above the subtrees from ``inputs``; :meth:`frame`
    is a joint's result, :meth:`write` puts them all out as 3×4 rows.
    """

    def __init__(self, skeleton: Skeleton, roots: Sequence[int], inputs: Frames) -> None:
        inside = set(int(r) for r in roots)
        for j in range(skeleton.n_joints):  # parents come first
            if int(skeleton.parents[j]) in inside:
                inside.add(j)
        self.joints: list[int] = sorted(inside)
        self._joints: list[_Joint] = []
        self._slot: dict[int, int] = {}
        above_root = Frame()  # the identity
        for j in self.joints:
            p = int(skeleton.parents[j])
            parent = self.frame(p) if p in self._slot else above_root if p < 0 else inputs.frame(p)
            dofs = [
                _Dof(d, int(skeleton.dof_kind[d]) == DofKind.ROTATION, skeleton.dof_axis[d])
                for d in range(skeleton.dof_slices[j].start, skeleton.dof_slices[j].stop)
            ]
            self._slot[j] = len(self._joints)
            self._joints.append(_Joint(parent, skeleton.offsets[j].tolist(), dofs))
        self._rows: list[float] = [0.0] * (12 * len(self._joints))

    def frame(self, joint: int) -> Frame:
        return self._joints[self._slot[joint]].frame

    def compute(self, q: list[float]) -> None:
        for joint in self._joints:
            r00, r01, r02 = 1.0, 0.0, 0.0
            r10, r11, r12 = 0.0, 1.0, 0.0
            r20, r21, r22 = 0.0, 0.0, 1.0
            tx, ty, tz = joint.ox, joint.oy, joint.oz
            for dof in joint.dofs:
                v = q[dof.index]
                if not dof.rotation:
                    tx += v * dof.ax
                    ty += v * dof.ay
                    tz += v * dof.az
                    continue
                m00, m01, m02, m10, m11, m12, m20, m21, m22 = _rotation(dof, v)
                r00, r01, r02, r10, r11, r12, r20, r21, r22 = (
                    r00 * m00 + r01 * m10 + r02 * m20, r00 * m01 + r01 * m11 + r02 * m21,
                    r00 * m02 + r01 * m12 + r02 * m22, r10 * m00 + r11 * m10 + r12 * m20,
                    r10 * m01 + r11 * m11 + r12 * m21, r10 * m02 + r11 * m12 + r12 * m22,
                    r20 * m00 + r21 * m10 + r22 * m20, r20 * m01 + r21 * m11 + r22 * m21,
                    r20 * m02 + r21 * m12 + r22 * m22,
                )  # fmt: skip
            a, w = joint.parent, joint.frame
            w.r00 = a.r00 * r00 + a.r01 * r10 + a.r02 * r20
            w.r01 = a.r00 * r01 + a.r01 * r11 + a.r02 * r21
            w.r02 = a.r00 * r02 + a.r01 * r12 + a.r02 * r22
            w.tx = a.r00 * tx + a.r01 * ty + a.r02 * tz + a.tx
            w.r10 = a.r10 * r00 + a.r11 * r10 + a.r12 * r20
            w.r11 = a.r10 * r01 + a.r11 * r11 + a.r12 * r21
            w.r12 = a.r10 * r02 + a.r11 * r12 + a.r12 * r22
            w.ty = a.r10 * tx + a.r11 * ty + a.r12 * tz + a.ty
            w.r20 = a.r20 * r00 + a.r21 * r10 + a.r22 * r20
            w.r21 = a.r20 * r01 + a.r21 * r11 + a.r22 * r21
            w.r22 = a.r20 * r02 + a.r21 * r12 + a.r22 * r22
            w.tz = a.r20 * tx + a.r21 * ty + a.r22 * tz + a.tz

    def write(self) -> list[float]:
        """Every joint's world matrix as 3×4 rows, in the order of :attr:`joints`: one list,
        overwritten each time (each float replaced frees one the next can reuse)."""
        out = self._rows
        o = 0
        for joint in self._joints:
            w = joint.frame
            out[o], out[o + 1], out[o + 2], out[o + 3] = w.r00, w.r01, w.r02, w.tx
            out[o + 4], out[o + 5], out[o + 6], out[o + 7] = w.r10, w.r11, w.r12, w.ty
            out[o + 8], out[o + 9], out[o + 10], out[o + 11] = w.r20, w.r21, w.r22, w.tz
            o += 12
        return out


def _rotation(
    dof: _Dof, theta: float
) -> tuple[float, float, float, float, float, float, float, float, float]:
    """The rotation matrix of ``dof`` at ``theta``, row-major."""
    c, s = math.cos(theta), math.sin(theta)
    if dof.principal == 0:
        s *= dof.sign
        return 1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c
    if dof.principal == 1:
        s *= dof.sign
        return c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c
    if dof.principal == 2:
        s *= dof.sign
        return c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0
    # Rodrigues: R = I + sin θ·K + (1 − cos θ)·K², K the axis' cross-product matrix
    x, y, z = dof.ax, dof.ay, dof.az
    k = 1.0 - c
    return (
        1.0 + k * (x * x - 1.0), k * x * y - s * z, k * x * z + s * y,
        k * x * y + s * z, 1.0 + k * (y * y - 1.0), k * y * z - s * x,
        k * x * z - s * y, k * y * z + s * x, 1.0 + k * (z * z - 1.0),
    )  # fmt: skip

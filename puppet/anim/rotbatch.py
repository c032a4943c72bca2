"""Rotation maths over many frames at once: every function takes stacks ``(..., 3, 3)``.

Retargeting works on whole clips, so each step is one numpy call over all
frames (and often all joints) instead of a Python loop per frame. Matrices
rotate column vectors; Euler orders are the rig's (``"zxy"`` is ``Rz·Rx·Ry``,
see :mod:`puppet.rig.skeleton`); the angle maths mirrors
:func:`puppet.maths.rot.euler_from_mat`, which handles one matrix at a time.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from puppet.anim import quat

Array = npt.NDArray[np.float64]

_AXIS = {"x": 0, "y": 1, "z": 2}
LOCKED = 1.0 - 1e-9  # |sin| of the middle angle past which an Euler decomposition is at gimbal lock


def axis_angle(axis: npt.ArrayLike, angle: npt.ArrayLike) -> Array:
    """Rodrigues, broadcast: unit ``axis (..., 3)`` and ``angle (...)`` → ``(..., 3, 3)``."""
    u = np.asarray(axis, dtype=float)
    a = np.asarray(angle, dtype=float)
    shape = np.broadcast_shapes(u.shape[:-1], a.shape)
    u = np.broadcast_to(u, (*shape, 3))
    s, c = np.sin(a)[..., None, None], np.cos(a)[..., None, None]
    x, y, z = u[..., 0], u[..., 1], u[..., 2]
    zero = np.zeros(shape)
    k = np.stack(
        [np.stack([zero, -z, y], -1), np.stack([z, zero, -x], -1), np.stack([-y, x, zero], -1)], -2
    )
    outer = u[..., :, None] * u[..., None, :]
    eye = np.broadcast_to(np.eye(3), (*shape, 3, 3))
    return np.asarray(c * eye + s * k + (1.0 - c) * outer)


def principal(axis: int, angle: npt.ArrayLike) -> Array:
    """Rotations about x (0), y (1) or z (2) by ``angle (...)`` → ``(..., 3, 3)``."""
    a = np.asarray(angle, dtype=float)
    out = np.zeros((*a.shape, 3, 3))
    b, e = (axis + 1) % 3, (axis + 2) % 3
    c, s = np.cos(a), np.sin(a)
    out[..., axis, axis] = 1.0
    out[..., b, b] = c
    out[..., e, e] = c
    out[..., b, e] = -s
    out[..., e, b] = s
    return out


def euler_matrices(angles: npt.ArrayLike, order: str) -> Array:
    """``(..., 3)`` Euler angles applied as written → ``(..., 3, 3)``."""
    a = np.asarray(angles, dtype=float)
    r = principal(_AXIS[order[0]], a[..., 0])
    r = r @ principal(_AXIS[order[1]], a[..., 1])
    return np.asarray(r @ principal(_AXIS[order[2]], a[..., 2]))


def euler_angles(m: npt.ArrayLike, order: str) -> Array:
    """Angles ``(..., 3)`` with ``R = R_order[0](a) · R_order[1](b) · R_order[2](c)``.

    The principal solution (middle angle in [-π/2, π/2]); at gimbal lock the
    first angle is 0 and the last carries the rest. Use :func:`unwrap` for a
    sequence of frames.
    """
    m_in = np.asarray(m, dtype=float)
    r = m_in.reshape(-1, 3, 3)
    i, j, k = (_AXIS[a] for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    rik = np.clip(sign * r[..., i, k], -1.0, 1.0)
    b = np.arcsin(rik)
    a = np.arctan2(-sign * r[..., j, k], r[..., k, k])
    c = np.arctan2(-sign * r[..., i, j], r[..., i, i])
    locked = np.abs(rik) >= LOCKED
    if np.any(locked):
        # a = 0, so R = R_j(b)·R_k(c): c from R_j(b)ᵀ·R
        rest = np.swapaxes(principal(j, b[locked]), -1, -2) @ r[locked]
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        a[locked] = 0.0
        c[locked] = np.arctan2(rest[..., k2, k1], rest[..., k1, k1])
    return np.stack([a, b, c], axis=-1).reshape((*m_in.shape[:-2], 3))


def twist_angle(m: npt.ArrayLike, axis: npt.ArrayLike) -> Array:
    """The angle about unit ``axis`` of the swing–twist split of ``R`` (radians, (-π, π])."""
    q = quat.from_matrix(m)  # w ≥ 0
    u = np.asarray(axis, dtype=float)
    proj = np.sum(q[..., 1:] * u, axis=-1)
    return np.asarray(2.0 * np.arctan2(proj, q[..., 0]))


def unwrap(angles: npt.ArrayLike, axis: int = 0) -> Array:
    """Remove 2π jumps between consecutive frames (``axis`` is the frame axis)."""
    a = np.asarray(angles, dtype=float)
    if a.shape[axis] < 2:
        return a
    return np.asarray(np.unwrap(a, axis=axis))


def from_to(u: npt.ArrayLike, v: npt.ArrayLike) -> Array:
    """The smallest rotations taking unit vectors ``u (..., 3)`` onto ``v (..., 3)``."""
    ua = np.asarray(u, dtype=float)
    va = np.asarray(v, dtype=float)
    axis = np.cross(ua, va)
    s = np.linalg.norm(axis, axis=-1)
    c = np.sum(ua * va, axis=-1)
    safe = np.where(s[..., None] > 1e-12, axis / np.maximum(s, 1e-300)[..., None], _perp(ua))
    return axis_angle(safe, np.arctan2(s, c))


def _perp(u: Array) -> Array:
    other = np.where(np.abs(u[..., :1]) < 0.9, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    p = np.cross(u, other)
    return np.asarray(p / np.maximum(np.linalg.norm(p, axis=-1, keepdims=True), 1e-300))


def triad(primary: npt.ArrayLike, secondary: npt.ArrayLike) -> Array:
    """Orthonormal frames (columns ``e1 = primary``, ``e2`` ⟂ in the plane of ``secondary``)."""
    e1 = np.asarray(primary, dtype=float)
    e1 = e1 / np.linalg.norm(e1, axis=-1, keepdims=True)
    s = np.asarray(secondary, dtype=float)
    e2 = s - np.sum(s * e1, axis=-1, keepdims=True) * e1
    e2 = e2 / np.linalg.norm(e2, axis=-1, keepdims=True)
    e3 = np.cross(e1, e2)
    return np.stack([e1, e2, e3], axis=-1)


def best_rotation(src: npt.ArrayLike, dst: npt.ArrayLike, weights: npt.ArrayLike) -> Array:
    """The rotation ``A`` minimising ``Σ w |A·src_i − dst_i|²`` (Kabsch, Wahba's problem)."""
    s = np.asarray(src, dtype=float)
    d = np.asarray(dst, dtype=float)
    w = np.asarray(weights, dtype=float)
    h = np.einsum("n,ni,nj->ij", w, s, d)
    u, _sv, vt = np.linalg.svd(h)
    flip = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return np.asarray(vt.T @ np.diag([1.0, 1.0, flip]) @ u.T)


def angle_of(m: npt.ArrayLike) -> Array:
    """Rotation angles (0..π) of ``(..., 3, 3)``."""
    r = np.asarray(m, dtype=float)
    c = (r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2] - 1.0) * 0.5
    # acos loses precision near 0: atan2 of |axis·sin| and cos
    v = np.stack(
        [r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], r[..., 1, 0] - r[..., 0, 1]], -1
    )
    return np.asarray(np.arctan2(0.5 * np.linalg.norm(v, axis=-1), np.clip(c, -1.0, 1.0)))


# --------------------------------------------------------------------------- entries first
# Stacks of many small matrices multiply fastest as "entries first" arrays,
# ``m[i, j]`` being entry (i, j) of every matrix at once (shape (3, 3, ...)):
# a product's sums run over long contiguous rows, where matmul on (..., 3, 3)
# stacks pays per matrix.


def soa_mul(a: Array, b: Array, transpose_a: bool = False) -> Array:
    """Products ``a·b`` (or ``aᵀ·b``) of entries-first stacks ``(3, 3, ...)``, broadcast."""
    return np.einsum("ki...,kj...->ij..." if transpose_a else "ik...,kj...->ij...", a, b)


def soa_apply(a: Array, v: Array) -> Array:
    """Matrix–vector products of an entries-first stack ``(3, 3, ...)`` and ``v (3, ...)``."""
    return np.einsum("ik...,k...->i...", a, v)


def to_soa(m: npt.ArrayLike) -> Array:
    """``(..., 3, 3)`` → entries first ``(3, 3, ...)`` (contiguous)."""
    return np.ascontiguousarray(np.moveaxis(np.asarray(m, dtype=float), (-2, -1), (0, 1)))


def from_soa(m: Array) -> Array:
    """Entries first ``(3, 3, ...)`` → ``(..., 3, 3)`` (a view)."""
    return np.moveaxis(m, (0, 1), (-2, -1))


def soa_euler_angles(m: Array, order: str) -> Array:
    """:func:`euler_angles` of an entries-first stack; angles last ``(..., 3)``."""
    i, j, k = (_AXIS[a] for a in order)
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    rik = np.clip(sign * m[i, k], -1.0, 1.0)
    a = np.arctan2(-sign * m[j, k], m[k, k])
    c = np.arctan2(-sign * m[i, j], m[i, i])
    out = np.stack([a, np.arcsin(rik), c], -1)
    locked = np.abs(rik) >= LOCKED
    if np.any(locked):  # rare: the general routine handles those matrices
        out[locked] = euler_angles(from_soa(m)[locked], order)
    return out


def soa_twist_angle(m: Array, axis: npt.ArrayLike) -> Array:
    """:func:`twist_angle` of an entries-first stack; ``axis (3, ...)`` broadcast."""
    u = np.asarray(axis, dtype=float)
    # 4w·v and 4w² of R's quaternion: atan2 of them is atan2(v·u, w) while w > 0
    proj = (m[2, 1] - m[1, 2]) * u[0] + (m[0, 2] - m[2, 0]) * u[1] + (m[1, 0] - m[0, 1]) * u[2]
    w4 = 1.0 + m[0, 0] + m[1, 1] + m[2, 2]
    angle = 2.0 * np.arctan2(proj, w4)
    near_half_turn = w4 < 1e-6
    if np.any(near_half_turn):
        full = twist_angle(from_soa(m), np.moveaxis(np.broadcast_to(u, (3, *angle.shape)), 0, -1))
        angle[near_half_turn] = full[near_half_turn]
    return np.asarray(angle)

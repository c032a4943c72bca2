"""Quaternions as a Lie group: the product, the inverse (conjugate), the log and exp maps.

Same ``(w, x, y, z)`` convention as :mod:`puppet.anim.quat`. The log map of a
unit quaternion is its rotation vector halved (``v`` with ``exp(v) = q``), so
small rotations around a reference add like vectors there: gap filling and
smoothing work on such vectors and map back, staying on the unit sphere.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from puppet.anim.quat import normalize

Array = npt.NDArray[np.float64]


def mul(a: npt.ArrayLike, b: npt.ArrayLike) -> Array:
    """Hamilton product ``a·b`` (broadcast over leading axes)."""
    p, q = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    w1, x1, y1, z1 = np.moveaxis(p, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def conj(q: npt.ArrayLike) -> Array:
    out = np.array(q, dtype=float)
    out[..., 1:] *= -1
    return out


def log(q: npt.ArrayLike) -> Array:
    """``(..., 3)``: half the rotation vector of unit quaternions (w ≥ 0 side taken)."""
    qa = normalize(q)
    qa = np.where(qa[..., :1] < 0, -qa, qa)
    v = qa[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = np.arctan2(s, qa[..., :1])
    # angle/sin(angle) → 1 as the rotation vanishes
    scale = np.where(s > 1e-12, angle / np.maximum(s, 1e-300), 1.0)
    return np.asarray(v * scale)


def exp(v: npt.ArrayLike) -> Array:
    """Unit quaternions ``(..., 4)`` of vectors ``(..., 3)`` (inverse of :func:`log`)."""
    va = np.asarray(v, dtype=float)
    a = np.linalg.norm(va, axis=-1, keepdims=True)
    sinc = np.where(a > 1e-12, np.sin(a) / np.maximum(a, 1e-300), 1.0)
    return np.concatenate([np.cos(a), va * sinc], axis=-1)

"""Orientations between keys for rigid bodies: quaternion slerp, or matrices lerped.

The lecture's contrast: interpolating the nine entries of two rotation matrices
linearly gives matrices that are no longer rotations — mid-way between two
orientations 90° apart the result scales the body by cos 45° across the turn
(its determinant drops to ½), and half a turn apart it collapses to a plane.
Slerp on unit quaternions stays a rotation at constant angular speed. ``quat``
is what a rigid body should use; ``matrix`` is kept to show why.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
import numpy.typing as npt

from puppet.anim import quat

Array = npt.NDArray[np.float64]
RotationInterp = Literal["quat", "matrix"]
METHODS: tuple[RotationInterp, ...] = ("quat", "matrix")


def interpolate_rotation(
    r0: npt.ArrayLike, r1: npt.ArrayLike, u: npt.ArrayLike, method: RotationInterp = "quat"
) -> Array:
    """(…, 3, 3) between rotation matrices ``r0`` (u = 0) and ``r1`` (u = 1)."""
    a = np.asarray(r0, dtype=float)
    b = np.asarray(r1, dtype=float)
    ua = np.asarray(u, dtype=float)
    if method == "matrix":
        w = ua[..., None, None]
        return np.asarray(a * (1.0 - w) + b * w)
    if method != "quat":
        raise ValueError(f"rotation interpolation is quat or matrix, not {method!r}")
    q = quat.slerp(quat.from_matrix(a), quat.from_matrix(b), ua)
    return np.asarray(quat.to_matrix(q))


def keyed_rotation(
    times: npt.ArrayLike, rotations: npt.ArrayLike, t: float, method: RotationInterp = "quat"
) -> Array:
    """The (3, 3) orientation at ``t`` from rotation keys; the end keys hold outside them."""
    ts = np.asarray(times, dtype=float).reshape(-1)
    rs = np.asarray(rotations, dtype=float).reshape(-1, 3, 3)
    if len(ts) == 1 or t <= ts[0]:
        return np.asarray(rs[0].copy())
    if t >= ts[-1]:
        return np.asarray(rs[-1].copy())
    i = int(np.searchsorted(ts, t, side="right")) - 1
    u = (t - ts[i]) / (ts[i + 1] - ts[i])
    return interpolate_rotation(rs[i], rs[i + 1], u, method)

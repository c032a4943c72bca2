"""Each joint's pose in its parent's frame, from the world matrices FK computed.

Streams (OSC, VMC, Foxglove) and takes' frame transforms send joints this way.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from puppet.anim import quat


def local_poses(
    world: np.ndarray,
    parents: np.ndarray,
    quats: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """Each joint's position and quaternion in its parent's frame, ``(n, 7)``; roots: world.

    ``quats``: rotation matrices ``(n, 3, 3)`` → quaternions (x, y, z, w), w ≥ 0
    (default: :func:`puppet.anim.quat.from_matrix`; a stream may pass a faster equal one).
    """
    r, t = world[:, :3, :3], world[:, :3, 3]
    has = parents >= 0
    p = np.where(has, parents, 0)
    rp_t = np.where(has[:, None, None], np.swapaxes(r[p], 1, 2), np.eye(3))
    tp = np.where(has[:, None], t[p], 0.0)
    local_r = rp_t @ r  # rigid: the parent's inverse is its transpose
    local_t = np.einsum("nij,nj->ni", rp_t, t - tp)
    q = quats(local_r) if quats is not None else quat.to_xyzw(quat.from_matrix(local_r))
    return np.concatenate([local_t, q], axis=1)

"""Pose: the mutable per-tick state of a skeleton, allocated once."""

from __future__ import annotations

import numpy as np

from puppet.rig.skeleton import Skeleton


class Pose:
    """Joint values ``q`` and the world matrices FK writes into ``world``."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        self.q = skeleton.rest_q.copy()
        self.world = np.tile(np.eye(4), (skeleton.n_joints, 1, 1))

    def reset(self) -> None:
        np.copyto(self.q, self.skeleton.rest_q)

    def value(self, dof: str) -> float:
        return float(self.q[self.skeleton.dof_index[dof]])

    def position(self, joint: str) -> np.ndarray:
        """World position of a joint (a view into ``world``)."""
        return self.world[self.skeleton.index[joint], :3, 3]

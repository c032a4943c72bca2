"""The dynamics stage: the animated pose in, the spring chains' rotations out.

The pipeline calls :meth:`DynamicsStage.restore` before its limits and FK
(so FK sees the animated pose), then :meth:`DynamicsStage.step` on the
animated world matrices; ``step`` writes the chain joints' rotations into
``q``, within their limits, and the pipeline runs FK again.

Each swinging joint gets the world rotation that turns its animated bone onto
the simulated one by the shortest arc (the animated twist is kept); ball joints
read that back as Euler angles in their order, hinges as the angle about their
axis.
"""

from __future__ import annotations

import itertools

import numpy as np

from puppet.dynamics.config import ChainSpec, ColliderSpec, DynamicsSection
from puppet.dynamics.sim import ChainParams, SpringChains
from puppet.rig import Pose, Skeleton
from puppet.rig.skeleton import JointKind

_ORDER = {o: tuple("xyz".index(a) for a in o) for o in ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")}


class _Group:
    """The chains of one sub-step rate and how their bones map onto the rig."""

    def __init__(self, skeleton: Skeleton, chains: list[ChainSpec]) -> None:
        colliders: list[ColliderSpec] = []
        params = []
        rot_j: list[int] = []
        child_j: list[int] = []
        slot: list[tuple[int, int]] = []
        parent_of: list[int] = []  # per bone: its parent bone, or −1 − its chain
        self.roots: list[int] = []
        self.root_parents: list[int] = []
        pos = skeleton.offsets
        for c, spec in enumerate(chains):
            path = skeleton.chain(spec.root, spec.tip)
            hits = []
            for col in spec.colliders:
                if col not in colliders:
                    colliders.append(col)
                hits.append(colliders.index(col))
            lengths = tuple(float(np.linalg.norm(pos[j])) for j in path[1:])
            params.append(
                ChainParams(
                    lengths,
                    spec.stiffness,
                    spec.drag,
                    spec.mass,
                    spec.gravity,
                    spec.radius,
                    spec.ground,
                    tuple(hits),
                    spec.follow_parent,
                )
            )
            self.roots.append(path[0])
            self.root_parents.append(int(skeleton.parents[path[0]]))
            for n, (j, child) in enumerate(itertools.pairwise(path)):
                parent_of.append(len(rot_j) - 1 if n else -1 - c)
                rot_j.append(j)
                child_j.append(child)
                slot.append((c, n))
        self.sim = SpringChains(params, [c.radius for c in colliders], chains[0].substep_hz)
        n_chains, width = len(chains), self.sim.lengths.shape[1]
        self.rot_j = np.array(rot_j, dtype=np.intp)
        self.child_j = np.array(child_j, dtype=np.intp)
        self.slot_c = np.array([c for c, _ in slot], dtype=np.intp)
        self.slot_n = np.array([n for _, n in slot], dtype=np.intp)
        self.roots_a = np.array(self.roots, dtype=np.intp)
        # the parent rotation of every bone, gathered from [simulated bones; anchors' parents]
        n_b = len(rot_j)
        self.parent_idx = np.array([p if p >= 0 else n_b + (-1 - p) for p in parent_of])
        self.root_parent_a = np.array(self.root_parents, dtype=np.intp)
        self.col_j = np.array([skeleton.index[c.joint] for c in colliders], dtype=np.intp)
        ends = [[(*c.offset, 1.0), (*c.end, 1.0)] for c in colliders]
        self.col_local = np.array(ends, dtype=float).reshape(-1, 2, 4)
        self.bones = np.zeros((n_chains, width, 3))
        self.out_rot = np.zeros((n_b + n_chains, 3, 3))


class DynamicsStage:
    """All ``[[dynamics]]`` chains of a rig; see the module docstring."""

    def __init__(self, section: DynamicsSection, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        by_rate: dict[float, list[ChainSpec]] = {}
        for spec in section.chains:
            by_rate.setdefault(spec.substep_hz, []).append(spec)
        self.groups = [_Group(skeleton, chains) for _, chains in sorted(by_rate.items())]
        joints = np.concatenate([g.rot_j for g in self.groups])
        self.dofs = np.concatenate([np.arange(len(skeleton.dof_kind))[skeleton.dof_slices[j]]
                                    for j in joints])  # fmt: skip
        self._written = np.full(len(self.dofs), np.nan)
        self._animated = skeleton.rest_q[self.dofs].copy()
        # Writers back into q, per joint kind and Euler order: (bone indices into the
        # group's bones, q indices).
        self._ball: list[list[tuple[str, np.ndarray, np.ndarray]]] = []
        self._hinge: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        for g in self.groups:
            balls: dict[str, tuple[list[int], list[int]]] = {}
            hinge_b: list[int] = []
            hinge_q: list[int] = []
            for b, j in enumerate(g.rot_j):
                spec = skeleton.joints[j]
                dof = skeleton.dof_slices[j]
                if spec.kind is JointKind.HINGE:
                    hinge_b.append(b)
                    hinge_q.append(dof.start)
                else:
                    bs, qs = balls.setdefault(spec.order, ([], []))
                    bs.append(b)
                    qs.extend(range(dof.start, dof.stop))
            self._ball.append(
                [(o, np.array(bs), np.array(qs).reshape(-1, 3)) for o, (bs, qs) in balls.items()]
            )
            axes = skeleton.dof_axis[np.array(hinge_q, dtype=np.intp)]
            self._hinge.append((np.array(hinge_b, dtype=np.intp), np.array(hinge_q), axes))

    def restore(self, q: np.ndarray) -> None:
        """Put the animated values back into the chain dofs that nothing wrote this tick.

        A bound, IK-solved or layered dof is written every tick; an unbound one
        still holds the simulated value from the last tick, which is no animation.
        """
        cur = q[self.dofs]
        kept = cur == self._written
        self._animated = np.where(kept, self._animated, cur)
        q[self.dofs] = self._animated

    def step(self, now: float, pose: Pose) -> None:
        """Advance the chains to ``now`` from the animated ``pose.world``; write ``pose.q``."""
        world = pose.world
        q = pose.q
        for gi, g in enumerate(self.groups):
            pos = world[:, :3, 3]
            anim = pos[g.child_j] - pos[g.rot_j]
            g.bones[g.slot_c, g.slot_n] = anim
            capsules = np.einsum("kij,kej->kei", world[g.col_j, :3, :], g.col_local)
            g.sim.advance(now, pos[g.roots_a], g.bones, capsules)
            x = g.sim.x
            sim = x[g.slot_c, g.slot_n + 1] - x[g.slot_c, g.slot_n]
            turn = _shortest_arc(anim, sim)
            rot = g.out_rot
            n_b = len(g.rot_j)
            rot[:n_b] = turn @ world[g.rot_j, :3, :3]
            parents = world[g.root_parent_a, :3, :3]
            rot[n_b:] = np.where((g.root_parent_a >= 0)[:, None, None], parents, np.eye(3))
            local = np.swapaxes(rot[g.parent_idx], 1, 2) @ rot[:n_b]
            for order, bs, qs in self._ball[gi]:
                q[qs] = _euler(local[bs], order, q[qs])
            hb, hq, axes = self._hinge[gi]
            if len(hb):
                q[hq] = _hinge_angle(local[hb], axes)
        sk = self.skeleton
        q[self.dofs] = np.minimum(np.maximum(q[self.dofs], sk.lower[self.dofs]),
                                  sk.upper[self.dofs])  # fmt: skip
        self._written = q[self.dofs]


# [v]× (row-major) as entries of [v0, v1, v2, 0] with signs: one gather builds them all
_CROSS_AT = np.array([3, 2, 1, 2, 3, 0, 1, 0, 3])
_CROSS_SIGN = np.array([0.0, -1.0, 1.0, 1.0, 0.0, -1.0, -1.0, 1.0, 0.0])
_NEXT, _LAST = np.array([1, 2, 0]), np.array([2, 0, 1])


def _shortest_arc(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotations turning directions ``u`` onto ``w`` by the shortest arc."""
    u = u / np.maximum(np.sqrt((u * u).sum(axis=1)), 1e-12)[:, None]
    w = w / np.maximum(np.sqrt((w * w).sum(axis=1)), 1e-12)[:, None]
    v = u[:, _NEXT] * w[:, _LAST] - u[:, _LAST] * w[:, _NEXT]  # u × w
    c = (u * w).sum(axis=1)
    # R = c·I + [v]× + v·vᵀ/(1 + c); a half turn has no unique axis: keep the animated bone
    flip = c <= -1.0 + 1e-9
    cross = np.concatenate([v, np.zeros((len(v), 1))], axis=1)[:, _CROSS_AT] * _CROSS_SIGN
    r: np.ndarray = (
        cross.reshape(-1, 3, 3)
        + v[:, :, None] * (v / np.where(flip, 1.0, 1.0 + c)[:, None])[:, None]
    )
    r += c[:, None, None] * np.eye(3)
    if flip.any():
        r[flip] = np.eye(3)
    return r


def _euler(r: np.ndarray, order: str, near: np.ndarray) -> np.ndarray:
    """Angles (B, 3) with ``R = R_order[0]·R_order[1]·R_order[2]``, wrapped near ``near``."""
    i, j, k = _ORDER[order]
    sign = 1.0 if (j - i) % 3 == 1 else -1.0
    a = np.arctan2(-sign * r[:, j, k], r[:, k, k])
    b = np.arcsin(np.minimum(np.maximum(sign * r[:, i, k], -1.0), 1.0))
    c = np.arctan2(-sign * r[:, i, j], r[:, i, i])
    out = np.stack([a, b, c], axis=1)
    tau = 2.0 * np.pi
    wrapped: np.ndarray = out + tau * np.round((near - out) / tau)
    return wrapped


def _hinge_angle(r: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """The twist of each rotation about its hinge axis (the swing is dropped)."""
    vee = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], 1)
    trace = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    out: np.ndarray = 2.0 * np.arctan2(np.einsum("bd,bd->b", vee, axes), 1.0 + trace)
    return out

"""The dynamics stage: the animated pose in, the spring chains' rotations out.

The pipeline calls :meth:`DynamicsStage.restore` before its limits and FK
(so FK sees the animated pose), then :meth:`DynamicsStage.step` on the
animated world matrices; ``step`` writes the chain joints' rotations into
``q``, within their limits, and the world matrices of the chains' subtrees.

Two paths do this: numpy over all chains at once (:mod:`puppet.dynamics.sim`,
then FK of the whole rig), and plain floats one particle at a time
(:mod:`puppet.dynamics.kernel`, then FK of the chains' subtrees,
:mod:`puppet.rig.subtree`). The plain path runs when the build compiled it,
the numpy one from source, where it is the faster.

Each swinging joint gets the world rotation that turns its animated bone onto
the simulated one by the shortest arc (the animated twist is kept); ball joints
read that back as Euler angles in their order, hinges as the angle about their
axis.
"""

from __future__ import annotations

import itertools
import struct

import numpy as np

from puppet import compiled
from puppet.dynamics import kernel
from puppet.dynamics.config import ChainSpec, ColliderSpec, DynamicsSection
from puppet.dynamics.kernel import EULER_AXES, ChainKernel
from puppet.dynamics.sim import ChainParams, SpringChains, any_of, clip
from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.rig.skeleton import JointKind
from puppet.rig.subtree import Frame, Frames, SubtreeFK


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
        self.paths: list[list[int]] = []
        self.hits: list[list[int]] = []
        for c, spec in enumerate(chains):
            path = skeleton.chain(spec.root, spec.tip)
            hits = []
            for col in spec.colliders:
                if col not in colliders:
                    colliders.append(col)
                hits.append(colliders.index(col))
            self.paths.append(path)
            self.hits.append(hits)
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
        self.params = params
        self.colliders = colliders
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
        self.sim_bones = np.zeros((n_chains, width, 3))
        self.slot_flat = self.slot_c * width + self.slot_n
        # the rotations of [simulated bones; anchors' parents] (a root anchor's: identity)
        self.out_rot = np.tile(np.eye(3), (n_b + n_chains, 1, 1))
        self.moved_roots = n_b + np.flatnonzero(self.root_parent_a >= 0)
        self.moved_parents = self.root_parent_a[self.root_parent_a >= 0]
        self.local = np.zeros((n_b, 3, 3))


class DynamicsStage:
    """All ``[[dynamics]]`` chains of a rig; see the module docstring. ``plain`` picks
    the path (default: the plain one where it is compiled)."""

    def __init__(
        self, section: DynamicsSection, skeleton: Skeleton, plain: bool | None = None
    ) -> None:
        self.skeleton = skeleton
        self.fk = ForwardKinematics(skeleton)
        by_rate: dict[float, list[ChainSpec]] = {}
        for spec in section.chains:
            by_rate.setdefault(spec.substep_hz, []).append(spec)
        self.groups = [_Group(skeleton, chains) for _, chains in sorted(by_rate.items())]
        joints = np.concatenate([g.rot_j for g in self.groups])
        self.dofs = np.concatenate([np.arange(len(skeleton.dof_kind))[skeleton.dof_slices[j]]
                                    for j in joints])  # fmt: skip
        self._written = np.full(len(self.dofs), np.nan)
        self._lower = skeleton.lower[self.dofs]
        self._upper = skeleton.upper[self.dofs]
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
        self.plain = compiled.is_compiled(kernel) if plain is None else plain
        if self.plain:
            self._plain_path()

    def _plain_path(self) -> None:
        """The kernels, the subtree FK and the gathers between them and the pose."""
        sk = self.skeleton
        self._inputs = Frames()  # the world matrices above the chains' subtrees
        self.subtree = SubtreeFK(sk, [r for g in self.groups for r in g.roots], self._inputs)
        inside = set(self.subtree.joints)

        def frame_of(joint: int) -> Frame:
            return self.subtree.frame(joint) if joint in inside else self._inputs.frame(joint)

        self.kernels = [
            ChainKernel(frame_of, sk, g.params, g.paths, g.hits,
                        [(sk.index[c.joint], c.radius, c.offset, c.end) for c in g.colliders],
                        g.sim.hz)
            for g in self.groups
        ]  # fmt: skip
        rows = np.arange(12)  # a 4×4 matrix's first three rows
        self._in_rows = 16 * np.array(self._inputs.joints, dtype=np.intp)[:, None] + rows
        self._in_rows = self._in_rows.reshape(-1)
        joints = np.array(self.subtree.joints, dtype=np.intp)
        self._out_rows = (16 * joints[:, None] + rows).reshape(-1)
        # struct packs a list of floats into memory faster than numpy converts one
        self._pack = struct.Struct(f"{len(self._out_rows)}d")
        self._pack_q = struct.Struct(f"{sk.n_dofs}d")
        self._out = bytearray(self._pack.size)
        self._out_q = bytearray(self._pack_q.size)

    def particles(self, group: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """A group's state, whichever path runs: the particles now and one sub-step
        before, (chains, N + 1, 3) with index 0 the anchor, and this tick's animated bone
        vectors, (chains, N, 3); zero past a shorter chain's tip."""
        g = self.groups[group]
        if not self.plain:
            x, x_prev = g.sim.x.copy(), g.sim.x_prev.copy()
            for c, m in enumerate(g.sim.n_bones):  # the padding repeats the tip
                x[c, m + 1 :] = x_prev[c, m + 1 :] = 0.0
            return x, x_prev, g.bones.copy()
        chains = self.kernels[group].chains
        x, x_prev, bones = np.zeros_like(g.sim.x), np.zeros_like(g.sim.x), np.zeros_like(g.bones)
        for c, chain in enumerate(chains):
            for n, p in enumerate(chain.particles):
                x[c, n], x_prev[c, n] = (p.x, p.y, p.z), (p.px, p.py, p.pz)
            for n, b in enumerate(chain.bones):
                bones[c, n] = (b.b1x, b.b1y, b.b1z)
        return x, x_prev, bones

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
        """Advance the chains to ``now`` from the animated ``pose.world``; write ``pose.q``
        and the world matrices of the chains' subtrees."""
        if self.plain:
            self._step_plain(now, pose)
        else:
            self._step_numpy(now, pose)
            self.fk.compute(pose)

    def _step_plain(self, now: float, pose: Pose) -> None:
        world = pose.world.reshape(-1)
        self._inputs.read(world.take(self._in_rows).tolist())
        q: list[float] = pose.q.tolist()
        # the animated pose of the subtrees again, in plain floats: cheaper than carrying
        # all their world matrices over from numpy (only those above them come over)
        self.subtree.compute(q)
        for k in self.kernels:
            k.step(now, q)
        self.subtree.compute(q)  # the simulated one
        self._pack_q.pack_into(self._out_q, 0, *q)
        pose.q[:] = np.frombuffer(self._out_q)
        self._written = pose.q[self.dofs]
        self._pack.pack_into(self._out, 0, *self.subtree.write())
        world[self._out_rows] = np.frombuffer(self._out)

    def _step_numpy(self, now: float, pose: Pose) -> None:
        world = pose.world
        q = pose.q
        for gi, g in enumerate(self.groups):
            pos = world[:, :3, 3]
            anim = pos[g.child_j] - pos[g.rot_j]
            g.bones[g.slot_c, g.slot_n] = anim
            capsules = np.matmul(g.col_local, world[g.col_j, :3, :].swapaxes(1, 2))
            g.sim.advance(now, pos[g.roots_a], g.bones, capsules)
            x = g.sim.x
            sim = np.subtract(x[:, 1:], x[:, :-1], out=g.sim_bones).reshape(-1, 3)[g.slot_flat]
            turn = _shortest_arc(anim, sim)
            rot = g.out_rot
            n_b = len(g.rot_j)
            np.matmul(turn, world[g.rot_j, :3, :3], out=rot[:n_b])
            if len(g.moved_roots):  # the other anchors' parents stay the identity
                rot[g.moved_roots] = world[g.moved_parents, :3, :3]
            local = np.matmul(rot[g.parent_idx].swapaxes(1, 2), rot[:n_b], out=g.local)
            for order, bs, qs in self._ball[gi]:
                q[qs] = _euler(local[bs], order, q[qs])
            hb, hq, axes = self._hinge[gi]
            if len(hb):
                q[hq] = _hinge_angle(local[hb], axes)
        self._written = clip(q[self.dofs], self._lower, self._upper)
        q[self.dofs] = self._written


# The helpers below work component first, on (3, B) arrays: numpy's loops over a short
# inner axis (the 3 of a vector) cost more than their arithmetic at these sizes.
# [v]× + c·I, row-major, as a linear map of [v0, v1, v2, c]
_SKEW_DIAG = np.zeros((4, 9))
for _entry, _src, _sign in ((0, 3, 1), (1, 2, -1), (2, 1, 1), (3, 2, 1), (4, 3, 1), (5, 0, -1),
                            (6, 1, -1), (7, 0, 1), (8, 3, 1)):  # fmt: skip
    _SKEW_DIAG[_src, _entry] = _sign
_NEXT, _LAST = np.array([1, 2, 0]), np.array([2, 0, 1])


def _shortest_arc(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(B, 3, 3) rotations turning directions ``u`` onto ``w`` (B, 3) by the shortest arc."""
    uw = np.concatenate([u.T, w.T]).reshape(2, 3, -1)  # (2, 3, B)
    norm = np.sqrt(np.add.reduce(uw * uw, axis=1))
    uw /= np.maximum(norm, 1e-12)[:, None]
    nxt, lst = uw[:, _NEXT], uw[:, _LAST]
    v = nxt[0] * lst[1] - lst[0] * nxt[1]  # u × w
    c = np.add.reduce(uw[0] * uw[1], axis=0)
    # R = c·I + [v]× + v·vᵀ/(1 + c); a half turn has no unique axis: keep the animated bone
    flip = c <= -1.0 + 1e-9
    outer = v[:, None, :] * (v / np.where(flip, 1.0, 1.0 + c))[None, :, :]  # (3, 3, B)
    r: np.ndarray = np.matmul(np.concatenate([v, c[None]]).T, _SKEW_DIAG).reshape(-1, 3, 3)
    r += outer.transpose(2, 0, 1)
    if any_of(flip):
        r[flip] = np.eye(3)
    return r


def _euler_gather(order: str) -> tuple[np.ndarray, np.ndarray]:
    """Where ``_euler`` reads a row-major rotation, and the signs: rows 0–2 the
    numerators (a, sin b, c), rows 3 and 5 the denominators of a and c."""
    i, j, k = EULER_AXES[order]
    s = 1.0 if (j - i) % 3 == 1 else -1.0
    at = np.array([3 * j + k, 3 * i + k, 3 * i + j, 3 * k + k, 0, 3 * i + i])
    return at, np.array([-s, s, -s, 1.0, 1.0, 1.0])[:, None]


_EULER = {o: _euler_gather(o) for o in EULER_AXES}


def _euler(r: np.ndarray, order: str, near: np.ndarray) -> np.ndarray:
    """Angles (B, 3) with ``R = R_order[0]·R_order[1]·R_order[2]``, wrapped near ``near``."""
    at, sign = _EULER[order]
    g = r.reshape(-1, 9)[:, at].T * sign
    out = np.empty((3, len(r)))
    np.arctan2(g[0:3:2], g[3:6:2], out=out[0:3:2])
    np.arcsin(clip(g[1], -1.0, 1.0, out=out[1]), out=out[1])
    tau = 2.0 * np.pi
    wrapped: np.ndarray = out + tau * np.rint((near.T - out) / tau)
    return wrapped.T


def _hinge_angle(r: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """The twist of each rotation about its hinge axis (the swing is dropped)."""
    vee = np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], 1)
    trace = r[:, 0, 0] + r[:, 1, 1] + r[:, 2, 2]
    out: np.ndarray = 2.0 * np.arctan2(np.einsum("bd,bd->b", vee, axes), 1.0 + trace)
    return out

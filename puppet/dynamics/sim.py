"""Spring-mass chains on a fixed time step: position Verlet with position-based constraints.

Each chain is a row of point masses hanging from an anchor (the animated
position of the chain's root joint). One sub-step of length ``h``, for every
particle of every chain at once (numpy over a padded ``(chains, particles, 3)``
array):

1. **Verlet integration** of ``m·a = −c·v + k·(x_parent + b − x) + m·g``: the
   lecture's spring-mass model with the medium's damping ``c`` (``drag``), a
   spring ``k`` (``stiffness``) per bone pulling its child particle toward
   where the animated bone vector ``b`` puts it from its (simulated) parent,
   and the parent the opposite way, and gravity. Velocity
   is the last displacement, damped exactly (``exp(−c/m·h)``), so the damping
   does not depend on ``h``.
2. **Bone lengths** (a position-based constraint): every bone keeps its
   predicted direction and gets its rest length back, and the chain is rebuilt
   from the anchor by a prefix sum. This is exact in one pass, needs no
   iteration and keeps every particle within the chain's reach of its anchor,
   so no input can make the state grow without bound.
3. **Collisions**: particles are pushed out of capsules (a sphere is a capsule
   of zero length) and above a ground plane, along the shortest way out.

A ``follow_parent`` chain (a VRM's spring bones) differs in two ways: each
bone's animated vector is first turned the way its simulated parent turned
(the pull is toward the animated pose *relative to the parent*) and pulls
nothing back on the parent, and step 2 places each bone from its parent's
placed end, one bone further out per pass, as a VRM viewer does.

The inputs (anchors, animated bone vectors, collider ends) arrive once per
loop tick and are interpolated linearly across the sub-steps in between, so a
250 Hz and a 1 kHz loop drive the same motion. The state is a pure function of
the tick times and inputs: no clock is read here.

This is the pure build's path; the compiled build runs the same model in plain
floats (:mod:`puppet.dynamics.kernel`), tested equal to this one.

At these sizes a sub-step's cost is the number of numpy calls, not their
arithmetic (this serves the pure build's ``dynamics_us_per_tick``): steps 1 and the predicted
bone vectors of 2 are one linear map of the state, so they are one batched
matmul with a matrix built at construction; the state (both particle
generations, the bones, gravity, the anchor) lives in one buffer that matrix
reads, and the two generations swap roles each sub-step instead of being
copied; everything the sub-steps of a tick share (their inputs, the capsules'
axes) is computed for all of them at once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MAX_SUBSTEPS = 100  # per tick: a stalled loop skips time rather than stalling further
_EPS = 1e-12
_ONES3 = np.ones(3)  # x @ ones: the sum of x's components, faster than a reduction
# clip as one ufunc call (np.clip wraps it in Python); numpy 2 moved numpy.core to _core
clip: np.ufunc = getattr(getattr(np, "_core", np.core), "umath").clip  # noqa: B009


def any_of(mask: np.ndarray) -> bool:
    """``mask.any()`` without the Python wrapper numpy puts around it."""
    return bool(np.logical_or.reduce(mask, axis=None))


@dataclass(frozen=True)
class ChainParams:
    lengths: tuple[float, ...]  # rest length of each bone, root outward
    stiffness: float = 5.0  # N/m
    drag: float = 0.1  # N·s/m
    mass: float = 0.05  # kg per particle
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s²
    radius: float = 0.02  # particle hit radius (m)
    ground: float | None = None  # ground plane height (world y)
    colliders: tuple[int, ...] = ()  # indices of the capsules this chain hits
    # pull each bone toward its animated direction as its simulated parent carries it
    # (VRM spring bones), not toward its animated direction in the world
    follow_parent: bool = False


class SpringChains:
    """Every chain of one sub-step rate, simulated together.

    ``advance(t, anchor, bones, capsules)`` takes the animated inputs of the
    tick at time ``t`` — ``anchor`` (C, 3), ``bones`` (C, N, 3) padded with
    zeros, ``capsules`` (K, 2, 3) collider segment ends, ``radii`` fixed at
    construction — and runs the sub-steps up to ``t``. ``x`` (C, N + 1, 3)
    holds the particles (index 0: the anchor), ``x_prev`` those of the sub-step
    before.
    """

    def __init__(
        self, chains: Sequence[ChainParams], capsule_radii: Sequence[float], substep_hz: float
    ) -> None:
        c = len(chains)
        n = max(len(p.lengths) for p in chains)
        k = len(capsule_radii)
        self.h = 1.0 / substep_hz
        self.hz = substep_hz
        self.n_bones = tuple(len(p.lengths) for p in chains)
        self.lengths = np.zeros((c, n, 1))
        for i, p in enumerate(chains):
            self.lengths[i, : len(p.lengths), 0] = p.lengths
        self.reach = self.lengths.sum(axis=(1, 2))
        self._reach2 = self.reach * self.reach
        self._len = self.lengths[..., 0].copy()
        floor = [-math.inf if p.ground is None else p.ground + p.radius for p in chains]
        self._floor = np.array(floor)[:, None]
        self._has_floor = any(p.ground is not None for p in chains)
        # the distance (and its square) at which a particle meets a capsule, 0 where it
        # cannot; laid out capsule first like the tests in _collide
        contact = np.zeros((c, n, k))
        for i, p in enumerate(chains):
            for j in p.colliders:
                contact[i, : len(p.lengths), j] = p.radius + capsule_radii[j]
        self._contact = np.ascontiguousarray(np.moveaxis(contact, 2, 0))  # (K, C, N)
        self._contact2 = self._contact * self._contact
        self._has_colliders = bool(contact.any())
        # The state buffer, rows per chain: two particle generations (N + 1 each), the
        # bones (N), gravity·h², the anchor, then the bone vectors the sub-step predicts
        # (N); the anchor and those vectors are contiguous, so their prefix sum is the chain.
        self._gen = (slice(0, n + 1), slice(n + 1, 2 * n + 2))
        self._b = slice(2 * n + 2, 3 * n + 2)
        g_row, self._a = 3 * n + 2, 3 * n + 3
        self._d = slice(3 * n + 4, 4 * n + 4)
        self._reads = 3 * n + 4
        self._buf = np.zeros((c, 4 * n + 4, 3))
        self._buf[:, g_row] = [[g * self.h**2 for g in p.gravity] for p in chains]
        self._cur = 0  # which generation holds x
        self._maps = (self._map(chains, n, 0), self._map(chains, n, 1))
        self._sq = np.zeros((c, n, 3))
        self._n2 = np.zeros((c, n))
        self._p = np.zeros((3, c, n))
        self._kbuf = np.zeros((c, n, k))
        self._kbuf2 = np.zeros((k, c, n))
        self._kbuf3 = np.zeros((k, c, n))
        self._hit = np.zeros((k, c, n), dtype=bool)
        self._k3 = np.zeros((3, k, c, n))
        self._k3b = np.zeros((3, k, c, n))
        # follow_parent chains (VRM spring bones): their rows (a slice when every chain is
        # one, so what is read from the buffer is a view), rest lengths and a buffer for
        # their predicted positions; head-first placement takes a pass per bone
        follow = [p.follow_parent for p in chains]
        self._any_follow = any(follow)
        self._follow: slice | np.ndarray = (
            slice(None) if all(follow) else np.flatnonzero(np.array(follow, dtype=bool))
        )
        self._passes = max((len(p.lengths) for p in chains if p.follow_parent), default=0)
        self._f_len = self._len[self._follow].copy()
        self._f_pred = np.zeros((int(sum(follow)), n + 1, 3))
        self._f_d = np.zeros((int(sum(follow)), 3))
        self._f_sq = np.zeros((int(sum(follow)), 3))
        self._f_norm = np.zeros(int(sum(follow)))
        # (time, anchor, bones, capsules) of the last tick
        self._prev: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._t0 = 0.0
        self._done = 0
        self.steps = 0  # sub-steps run in the last advance

    def _map(self, chains: Sequence[ChainParams], n: int, cur: int) -> np.ndarray:
        """(C, N, reads): the state rows → the predicted bone vectors, with generation
        ``cur`` holding x.

        Particle p's prediction is x + v·damp + the springs' pull + gravity, where
        v = x − x_prev, bone b pulls p = b + 1 by k·h²/m·(x_b + bone_b − x_p) and its
        parent the opposite way (not in a ``follow_parent`` chain); bone vector b is
        prediction b + 1 − prediction b (prediction 0: the new anchor).
        """
        x0 = self._gen[cur].start
        xp0 = self._gen[1 - cur].start
        b0 = self._b.start
        g_row, a_row = self._a - 1, self._a
        out = np.zeros((len(chains), n, self._reads))
        for c, p in enumerate(chains):
            m = len(p.lengths)
            damp = math.exp(-p.drag / p.mass * self.h)
            kh2 = p.stiffness / p.mass * self.h**2
            pred = np.zeros((m + 1, self._reads))
            pred[0, a_row] = 1.0
            for q in range(1, m + 1):
                row = pred[q]
                row[x0 + q] += 1.0 + damp
                row[xp0 + q] -= damp
                row[g_row] += 1.0
                # bone q − 1 pulls particle q toward x_{q−1} + bone_{q−1}
                row[x0 + q - 1] += kh2
                row[b0 + q - 1] += kh2
                row[x0 + q] -= kh2
                if q < m and not p.follow_parent:  # and bone q pulls it back
                    row[x0 + q] -= kh2
                    row[b0 + q] -= kh2
                    row[x0 + q + 1] += kh2
            out[c, :m] = pred[1:] - pred[:-1]
        return out

    @property
    def x(self) -> np.ndarray:
        return self._buf[:, self._gen[self._cur]]

    @property
    def x_prev(self) -> np.ndarray:
        return self._buf[:, self._gen[1 - self._cur]]

    def reset(self, anchor: np.ndarray, bones: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Put chains (all, or the ``rows`` mask) at the animated pose, at rest."""
        x = np.concatenate([anchor[:, None, :], anchor[:, None, :] + np.cumsum(bones, axis=1)], 1)
        cur, prev = self.x, self.x_prev
        if rows is None:
            cur[:] = x
            prev[:] = x
        else:
            cur[rows] = x[rows]
            prev[rows] = x[rows]

    def advance(
        self, t: float, anchor: np.ndarray, bones: np.ndarray, capsules: np.ndarray
    ) -> None:
        if self._prev is None:
            self.reset(anchor, bones)
            self._prev = (t, anchor.copy(), bones.copy(), capsules.copy())
            self._t0, self._done, self.steps = t, 0, 0
            return
        t_prev, a0, b0, c0 = self._prev
        da = anchor - a0
        jumped = np.matmul(da * da, _ONES3) > self._reach2
        if any_of(jumped):  # a teleport: those chains start over at the new pose
            self.reset(anchor, bones, jumped)
            a0 = np.where(jumped[:, None], anchor, a0)
            da = anchor - a0
        due = math.floor((t - self._t0) * self.hz + 1e-9)
        steps = due - self._done
        self._done = due
        span = t - t_prev
        self.steps = steps = min(max(steps, 0), MAX_SUBSTEPS)
        if steps:
            fs = []
            for s in range(due - steps + 1, due + 1):
                f = ((self._t0 + s * self.h) - t_prev) / span if span > 0 else 1.0
                fs.append(min(max(f, 0.0), 1.0))
            f_a = np.array(fs)[:, None]
            # interpolated flat (one long inner loop per call), then shaped per sub-step
            anchors = (a0.reshape(-1) + f_a * da.reshape(-1)).reshape(-1, *a0.shape)
            bones_s = (b0.reshape(-1) + f_a * (bones - b0).reshape(-1)).reshape(-1, *b0.shape)
            if self._has_colliders:
                dc = (capsules - c0).reshape(-1)
                caps = (c0.reshape(-1) + f_a * dc).reshape(-1, *c0.shape)
                a = caps[:, :, 0]
                ab = caps[:, :, 1] - a
                # t = (p − a)·ab / |ab|² = p·abi − off, the segment parameter of p
                abi = ab / np.maximum(np.matmul(ab * ab, _ONES3), _EPS)[..., None]
                off = np.matmul(a * abi, _ONES3)
                abi_t = abi.swapaxes(1, 2)
                a_c = a.transpose(2, 0, 1)[..., None, None]  # (3, S, K, 1, 1)
                ab_c = ab.transpose(2, 0, 1)[..., None, None]
            buf, b_rows, a_row, floor = self._buf, self._b, self._a, self._floor
            for i in range(steps):
                buf[:, b_rows] = bones_s[i]
                buf[:, a_row] = anchors[i]
                if self._any_follow:
                    self._carry()
                pts = self._substep()
                if self._has_colliders:
                    self._collide(pts, a_c[:, i], ab_c[:, i], abi_t[i], off[i])
                if self._has_floor:
                    height = pts[..., 1]
                    np.maximum(height, floor, out=height)
        self._prev = (t, anchor.copy(), bones.copy(), capsules.copy())

    def _substep(self) -> np.ndarray:
        """Verlet and the springs (one matmul), then the bone lengths: every predicted bone
        vector is scaled to its rest length and the chain rebuilt from its anchor."""
        buf = self._buf
        d = buf[:, self._d]
        np.matmul(self._maps[self._cur], buf[:, : self._reads], out=d)
        if self._any_follow:  # their predicted positions, for the head-first placement
            np.add.accumulate(buf[self._follow, self._a : self._d.stop], axis=1, out=self._f_pred)
        sq = np.multiply(d, d, out=self._sq)
        n2 = np.matmul(sq, _ONES3, out=self._n2)
        np.sqrt(n2, out=n2)
        np.maximum(n2, _EPS, out=n2)
        np.divide(self._len, n2, out=n2)
        d *= n2[..., None]
        self._cur = cur = 1 - self._cur
        x = buf[:, self._gen[cur]]
        np.add.accumulate(buf[:, self._a : self._d.stop], axis=1, out=x)
        if self._passes > 1:
            self._head_first(x)
        return x[:, 1:]  # the particles (a view)

    def _carry(self) -> None:
        """Turn the ``follow_parent`` chains' bone vectors in the buffer as their simulated
        parents turned: a child's animated vector by the shortest arc that takes its
        parent bone's animated direction onto the parent's simulated one."""
        buf, rows, b = self._buf, self._follow, self._b
        x = buf[rows, self._gen[self._cur]]
        bones = buf[rows, b]
        sim = x[:, 1:-1] - x[:, :-2]  # each bone's simulated parent bone
        anim = bones[:, :-1]
        a = anim / np.maximum(np.sqrt(np.matmul(anim * anim, _ONES3)), _EPS)[..., None]
        u = sim / np.maximum(np.sqrt(np.matmul(sim * sim, _ONES3)), _EPS)[..., None]
        k = _cross(a, u)
        c = np.matmul(a * u, _ONES3)[..., None]
        v = bones[:, 1:]
        kv = np.matmul(k * v, _ONES3)[..., None]
        turned = v * c + _cross(k, v) + k * kv / np.maximum(1.0 + c, 1e-9)
        buf[rows, b.start + 1 : b.stop] = turned

    def _head_first(self, x: np.ndarray) -> None:
        """Place the ``follow_parent`` chains' bones as a VRM viewer does: each tail at its
        rest length from its placed head toward its predicted position, root outward. The
        rebuild before this placed every first bone so already."""
        rows, pred, lengths = self._follow, self._f_pred, self._f_len
        xf = x[rows]  # a view when every chain follows its parent
        d, sq, norm = self._f_d, self._f_sq, self._f_norm
        scale = norm[:, None]
        for i in range(1, self._passes):
            head = xf[:, i]
            np.subtract(pred[:, i + 1], head, out=d)
            np.matmul(np.multiply(d, d, out=sq), _ONES3, out=norm)
            np.sqrt(norm, out=norm)
            np.maximum(norm, _EPS, out=norm)
            np.divide(lengths[:, i], norm, out=norm)
            np.multiply(d, scale, out=d)
            np.add(d, head, out=xf[:, i + 1])
        if self._passes < xf.shape[1] - 1:  # padding past the longest of them: its tip
            xf[:, self._passes + 1 :] = xf[:, self._passes, None]
        if not isinstance(rows, slice):
            x[rows] = xf

    def _collide(
        self, pts: np.ndarray, a: np.ndarray, ab: np.ndarray, abi_t: np.ndarray, off: np.ndarray
    ) -> None:
        """Push the particles ``pts`` (C, N, 3) out of every capsule they hit, along the
        shortest way out.

        Pairs are laid out component first, (3, K, C, N): numpy's loops over a short
        inner axis (the 3 of a vector) cost more than the arithmetic. ``a``, ``ab``
        (3, K, 1, 1) are the capsules' ends and axes, ``abi_t`` (3, K) and ``off`` (K,)
        give the segment parameter t = p·abi − off.
        """
        p = pts.transpose(2, 0, 1)
        t = np.matmul(pts, abi_t, out=self._kbuf)
        t -= off
        clip(t, 0.0, 1.0, out=t)
        # from the closest point on each segment to the particle
        ap = np.multiply(t.transpose(2, 0, 1), ab, out=self._k3)
        ap += a
        np.subtract(p[:, None], ap, out=ap)
        sq = np.multiply(ap, ap, out=self._k3b)
        dist = np.add.reduce(sq, axis=0, out=self._kbuf2)
        if not any_of(np.less(dist, self._contact2, out=self._hit)):
            return
        np.sqrt(dist, out=dist)
        depth = np.subtract(self._contact, dist, out=self._kbuf3)
        np.maximum(depth, 0.0, out=depth)
        np.maximum(dist, _EPS, out=dist)
        depth /= dist
        np.multiply(ap, depth, out=ap)
        push = np.add.reduce(ap, axis=1, out=self._p)
        pts += push.transpose(1, 2, 0)


_NEXT, _LAST = [1, 2, 0], [2, 0, 1]


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b over the last axis (np.cross costs several times more on small arrays)."""
    out: np.ndarray = a[..., _NEXT] * b[..., _LAST] - a[..., _LAST] * b[..., _NEXT]
    return out

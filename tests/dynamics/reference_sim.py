"""The spring chains' sub-step written the plain way (one numpy expression per term, as
the module docstring of ``puppet.dynamics.sim`` describes it): the reference the
restructured simulation is checked against."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from puppet.dynamics.sim import MAX_SUBSTEPS, ChainParams

_EPS = 1e-12


class ReferenceChains:
    """Every chain of one sub-step rate, simulated together.

    ``advance(t, anchor, bones, capsules)`` takes the animated inputs of the
    tick at time ``t`` — ``anchor`` (C, 3), ``bones`` (C, N, 3) padded with
    zeros, ``capsules`` (K, 2, 3) collider segment ends, ``radii`` fixed at
    construction — and runs the sub-steps up to ``t``. ``x`` (C, N + 1, 3)
    holds the particles (index 0: the anchor).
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
        col = np.array
        mass = col([p.mass for p in chains])[:, None, None]
        self._damp = np.exp(-col([p.drag for p in chains])[:, None, None] / mass * self.h)
        self._k_h2 = col([p.stiffness for p in chains])[:, None, None] / mass * self.h**2
        # a padded bone (past a shorter chain's tip) is no spring
        real = np.zeros((c, n, 1))
        for i, p in enumerate(chains):
            real[i, : len(p.lengths)] = 1.0
        self._k_h2 = self._k_h2 * real
        self._g_h2 = col([p.gravity for p in chains])[:, None, :] * self.h**2
        floor = [-math.inf if p.ground is None else p.ground + p.radius for p in chains]
        self._floor = col(floor)[:, None]
        self._has_floor = any(p.ground is not None for p in chains)
        # (C, N, K): the contact distance where a particle meets a capsule, 0 where it cannot
        self._contact = np.zeros((c, n, k))
        for i, p in enumerate(chains):
            for j in p.colliders:
                self._contact[i, : len(p.lengths), j] = p.radius + capsule_radii[j]
        self._has_colliders = bool(self._contact.any())
        self._follow = np.array([p.follow_parent for p in chains], dtype=bool)
        self._any_follow = bool(self._follow.any())
        self._react = (~self._follow).astype(float)[:, None, None]
        # head-first placement: one pass per bone of the longest follow_parent chain
        self._passes = max((len(p.lengths) for p in chains if p.follow_parent), default=0)
        self.x = np.zeros((c, n + 1, 3))
        self.x_prev = np.zeros((c, n + 1, 3))
        # (time, anchor, bones, capsules) of the last tick
        self._prev: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._t0 = 0.0
        self._done = 0
        self.steps = 0  # sub-steps run in the last advance

    def reset(self, anchor: np.ndarray, bones: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Put chains (all, or the ``rows`` mask) at the animated pose, at rest."""
        x = np.concatenate([anchor[:, None, :], anchor[:, None, :] + np.cumsum(bones, axis=1)], 1)
        if rows is None:
            self.x[:] = x
            self.x_prev[:] = x
        else:
            self.x[rows] = x[rows]
            self.x_prev[rows] = x[rows]

    def advance(
        self, t: float, anchor: np.ndarray, bones: np.ndarray, capsules: np.ndarray
    ) -> None:
        if self._prev is None:
            self.reset(anchor, bones)
            self._prev = (t, anchor.copy(), bones.copy(), capsules.copy())
            self._t0, self._done, self.steps = t, 0, 0
            return
        t_prev, a0, b0, c0 = self._prev
        jumped = np.sqrt(((anchor - a0) ** 2).sum(axis=1)) > self.reach
        if jumped.any():  # a teleport: those chains start over at the new pose
            self.reset(anchor, bones, jumped)
            a0 = np.where(jumped[:, None], anchor, a0)
        due = math.floor((t - self._t0) * self.hz + 1e-9)
        steps = due - self._done
        self._done = due
        span = t - t_prev
        self.steps = steps = min(max(steps, 0), MAX_SUBSTEPS)
        if steps:
            da, db, dc = anchor - a0, bones - b0, capsules - c0
            for s in range(due - steps + 1, due + 1):
                f = ((self._t0 + s * self.h) - t_prev) / span if span > 0 else 1.0
                f = min(max(f, 0.0), 1.0)
                self._substep(a0 + f * da, b0 + f * db, c0 + f * dc)
        self._prev = (t, anchor.copy(), bones.copy(), capsules.copy())

    def _substep(self, anchor: np.ndarray, bones: np.ndarray, capsules: np.ndarray) -> None:
        x, x_prev = self.x, self.x_prev
        v = x - x_prev
        v *= self._damp
        np.copyto(x_prev, x)
        pts = x[:, 1:]
        if self._any_follow:
            bones = self._carried(bones)
        # each bone a spring toward its animated vector, pulling both its ends
        # (equal and opposite, so the springs conserve energy), plus gravity
        spring = x[:, :-1] + bones
        spring -= pts
        spring *= self._k_h2
        pull = spring + self._g_h2
        # a follow_parent chain's bone (VRM's) is pulled alone, its parent not pulled back
        pull[:, :-1] -= spring[:, 1:] * self._react
        pull += v[:, 1:]
        pull += pts  # the predicted positions
        x[:, 0] = anchor
        self._lengths(pull)
        if self._has_colliders:
            self._collide(capsules)
        if self._has_floor:
            np.maximum(pts[..., 1], self._floor, out=pts[..., 1])

    def _carried(self, bones: np.ndarray) -> np.ndarray:
        """Bone vectors turned as their simulated parents turn (for ``follow_parent`` chains).

        A child's animated vector is turned by the shortest arc that takes its
        parent bone's animated direction onto the parent's simulated one.
        """
        sim = np.diff(self.x, axis=1)[:, :-1]  # each bone's simulated parent bone
        anim = bones[:, :-1]
        a = anim / np.maximum(np.sqrt(np.einsum("cnd,cnd->cn", anim, anim)), _EPS)[..., None]
        b = sim / np.maximum(np.sqrt(np.einsum("cnd,cnd->cn", sim, sim)), _EPS)[..., None]
        k = np.cross(a, b)
        c = np.einsum("cnd,cnd->cn", a, b)[..., None]
        v = bones[:, 1:]
        kv = np.einsum("cnd,cnd->cn", k, v)[..., None]
        turned = v * c + np.cross(k, v) + k * kv / np.maximum(1.0 + c, 1e-9)
        out = bones.copy()
        np.copyto(out[:, 1:], turned, where=self._follow[:, None, None])
        return out

    def _lengths(self, predicted: np.ndarray) -> None:
        """Rebuild the chains from their anchors: predicted directions, rest lengths."""
        x = self.x
        d = np.diff(np.concatenate([x[:, :1], predicted], axis=1), axis=1)
        norm = np.sqrt(np.einsum("cnd,cnd->cn", d, d))[..., None]
        d *= self.lengths / np.maximum(norm, _EPS)
        np.cumsum(d, axis=1, out=x[:, 1:])
        x[:, 1:] += x[:, :1]
        if self._any_follow:
            # VRM's order: each tail at its length from its placed head. Each pass places
            # one more bone exactly, sweeping out from the anchor, all chains at once.
            follow = self._follow[:, None, None]
            for _ in range(self._passes - 1):  # the rebuild above placed the first bone
                d = predicted - x[:, :-1]
                norm = np.sqrt(np.einsum("cnd,cnd->cn", d, d))[..., None]
                d *= self.lengths / np.maximum(norm, _EPS)
                np.cumsum(d, axis=1, out=d)
                d += x[:, :1]
                np.copyto(x[:, 1:], d, where=follow)

    def _collide(self, capsules: np.ndarray) -> None:
        """Push particles out of every capsule they hit, along the shortest way out."""
        pts = self.x[:, 1:]
        a = capsules[:, 0]
        ab = capsules[:, 1] - a
        inv = 1.0 / np.maximum(np.einsum("kd,kd->k", ab, ab), _EPS)
        ap = pts[:, :, None, :] - a
        t = np.einsum("cnkd,kd->cnk", ap, ab)
        t *= inv
        np.minimum(np.maximum(t, 0.0, out=t), 1.0, out=t)
        ap -= t[..., None] * ab  # now: from the closest point on the segment to the particle
        dist = np.sqrt(np.einsum("cnkd,cnkd->cnk", ap, ap))
        depth = self._contact - dist
        np.maximum(depth, 0.0, out=depth)
        depth /= np.maximum(dist, _EPS)
        pts += np.einsum("cnkd,cnk->cnd", ap, depth)

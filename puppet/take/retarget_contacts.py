"""``--keep-contacts``: feet (and hands) that rest on the ground in the source stay put on the target.

Retargeting copies rotations, so a target with other leg proportions slides
its planted feet. Contacts are found on the source — an effector slower than
``SPEED`` hip heights per second and within ``HEIGHT`` hip heights of its
floor (heights along the source's up axis), for at least ``MIN_FRAMES``
frames — and each span is pinned on the
target where the retargeted effector was on average during it. The limb
(upper, lower, effector) reaches the pin with the analytic two-bone solve
(:func:`puppet.ik.two_bone.solve_two_bone`, bending in the plane it already
bends in) and the effector keeps its world orientation; the pin fades in and
out over ``BLEND_S`` around each span.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from puppet.anim import rotbatch
from puppet.anim.timewarp import smoothstep
from puppet.ik.two_bone import solve_two_bone
from puppet.take.retarget import Result, Retargeter
from puppet.take.upaxis import Y_UP

Array = npt.NDArray[np.float64]

SPEED = 0.2  # hip heights per second
HEIGHT = 0.06  # hip heights above the floor
MIN_FRAMES = 3
BLEND_S = 0.1
LIMBS = {
    "LeftFoot": ("LeftUpperLeg", "LeftLowerLeg"),
    "RightFoot": ("RightUpperLeg", "RightLowerLeg"),
    "LeftHand": ("LeftUpperArm", "LeftLowerArm"),
    "RightHand": ("RightUpperArm", "RightLowerArm"),
}


def contact_mask(
    p: Array, times: Array, floor: float, scale: float, up: Array = Y_UP
) -> npt.NDArray[np.bool_]:
    """Frames where the effector at positions ``p (frames, 3)`` rests on the floor (a height
    along ``up``)."""
    if len(p) < 2:
        return np.zeros(len(p), dtype=bool)
    speed = np.linalg.norm(np.gradient(p, times, axis=0), axis=1)
    mask = (speed < SPEED * scale) & (p @ up - floor < HEIGHT * scale)
    return drop_short(mask, MIN_FRAMES)


def drop_short(mask: npt.NDArray[np.bool_], n: int) -> npt.NDArray[np.bool_]:
    out = mask.copy()
    for a, b in spans(mask):
        if b - a + 1 < n:
            out[a : b + 1] = False
    return out


def spans(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """Inclusive (first, last) frames of each run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return [(int(a), int(b)) for a, b in zip(starts, ends)]


def pins(p: Array, times: Array, mask: npt.NDArray[np.bool_]) -> tuple[Array, Array]:
    """(pin point per frame, weight per frame): each span's mean position, faded in and out."""
    f = len(p)
    weight = np.zeros(f)
    point = p.copy()
    for a, b in spans(mask):
        pin = p[a : b + 1].mean(axis=0)
        dist = np.where(times < times[a], times[a] - times, np.maximum(times - times[b], 0.0))
        w = np.where(dist < BLEND_S, smoothstep(np.clip(1.0 - dist / BLEND_S, 0.0, 1.0)), 0.0)
        take = w > weight
        weight[take] = w[take]
        point[take] = pin
    return point, weight


def keep_contacts(
    r: Retargeter, result: Result, q_source: Array, times: Array
) -> tuple[Array, dict[str, Any]]:
    """The target joint values with contacts pinned, and a summary."""
    _, s_pos = r.source_fk.world(q_source)
    q = result.q.copy()
    t_rot, t_pos = result.rotations, result.positions
    by = r.by_bone
    scale = _hip_scale(r)
    up = r.source_up
    height = s_pos @ up  # (frames, joints), along the source's up
    feet_s = [by[b].source for b in ("LeftFoot", "RightFoot", "LeftToes", "RightToes") if b in by]
    floor_all = float(np.min(height[:, feet_s])) if feet_s else float(np.min(height))
    summary: dict[str, Any] = {"effectors": [], "spans": 0, "frames": {}}
    for effector, (upper, lower) in LIMBS.items():
        if not all(b in by for b in (effector, upper, lower)):
            continue
        e = by[effector]
        p_src = s_pos[:, e.source]
        floor = float(np.min(height[:, e.source])) if effector.endswith("Foot") else floor_all
        mask = contact_mask(p_src, times, floor, scale, up)
        if not mask.any():
            continue
        j0, j1, j2 = by[upper].target, by[lower].target, e.target
        point, weight = pins(t_pos[:, j2], times, mask)
        frames = np.flatnonzero(weight > 0)
        _reach(r, q, t_rot, t_pos, (j0, j1, j2), point, weight, frames)
        t_rot, t_pos = r.target_fk.world(q)
        summary["effectors"].append(effector)
        summary["spans"] += len(spans(mask))
        summary["frames"][effector] = int(mask.sum())
    return q, summary


def _hip_scale(r: Retargeter) -> float:
    from puppet.take.retarget import _hip_height

    h = _hip_height(r.source_rest[1], r.source_of, r.source_up)
    return h if h is not None and h > 1e-6 else 1.0


def _reach(
    r: Retargeter,
    q: Array,
    rot: Array,
    pos: Array,
    chain: tuple[int, int, int],
    point: Array,
    weight: Array,
    frames: npt.NDArray[np.intp],
) -> None:
    """Move the limb's dofs in ``q`` so its tip reaches ``point`` (blended by ``weight``)."""
    j0, j1, j2 = chain
    p0, p1, p2 = pos[frames, j0], pos[frames, j1], pos[frames, j2]
    goal = p2 + weight[frames, None] * (point[frames] - p2)
    mid = np.empty_like(p1)
    end = np.empty_like(p2)
    for k in range(len(frames)):
        a, b, c = p0[k], p1[k], p2[k]
        line = c - a
        n = np.linalg.norm(line)
        pole = b - a - (line @ (b - a)) / max(n * n, 1e-12) * line  # bend where it bends now
        m, t = solve_two_bone(
            tuple(a), float(np.linalg.norm(b - a)), float(np.linalg.norm(c - b)),
            tuple(goal[k]), tuple(pole),
        )  # fmt: skip
        mid[k], end[k] = m, t
    swing = rotbatch.from_to(_unit(p1 - p0), _unit(mid - p0))
    bent = (swing @ (p2 - p1)[..., None])[..., 0]
    bend = rotbatch.from_to(_unit(bent), _unit(end - mid))
    sk = r.target
    w0, w1, w2 = rot[frames, j0], rot[frames, j1], rot[frames, j2]
    par0 = _parent_rot(rot, frames, sk.parents[j0])
    par1 = swing @ _parent_rot(rot, frames, sk.parents[j1])
    par2 = bend @ swing @ _parent_rot(rot, frames, sk.parents[j2])
    locals_ = np.stack(
        [
            np.swapaxes(par0, -1, -2) @ (swing @ w0),
            np.swapaxes(par1, -1, -2) @ (bend @ swing @ w1),
            np.swapaxes(par2, -1, -2) @ w2,
        ],
        axis=0,
    )
    sub = q[frames]
    soa = rotbatch.to_soa(locals_)  # (3, 3, joints, frames)
    r.to_dofs(np.array(chain, dtype=np.intp), soa, sub, near=True)
    q[frames] = sub


def _parent_rot(rot: Array, frames: npt.NDArray[np.intp], parent: int) -> Array:
    if parent < 0:
        return np.broadcast_to(np.eye(3), (len(frames), 3, 3))
    return rot[frames, parent]


def _unit(v: Array) -> Array:
    return np.asarray(v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12))

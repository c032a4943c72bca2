"""Missing data: find the gaps of a take's joints and fill them with splines.

A gap is a run of frames where a joint's values are not measurements:

* NaN (an imported clip with missing samples, a take written with nulls);
* stale input: the frames record which channels were not fresh (``stale``
  in ``/puppet/solved``) and the events when a device went stale, offline or
  faulted; the take's config says which joints those channels drive (a
  binding's joint target, or an IK goal's joint and the chains it moves).
  Meanwhile the bindings held or relaxed those joints: not what was performed.

A gap is filled between its anchors, the good frames either side, with a
cubic Hermite whose end velocities are estimated from the anchors'
neighbouring good frames (one-sided, second order). Translations and hinges
are filled per dof; a ball (or free) joint's orientation is filled on the
quaternion manifold: a Hermite in the log map at the first anchor (the
squad family), which becomes a slerp when an anchor has no neighbour for its
velocity. Euler angles come back continuous with the frames around them.
A gap at the start or end of the take has one anchor only and holds it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from puppet.anim import qcurve
from puppet.anim.quat import from_euler, hemisphere_continuous, to_euler
from puppet.errors import TakeError
from puppet.rig.skeleton import DofKind, JointKind, Skeleton
from puppet.take.reader import Take

Array = npt.NDArray[np.float64]
NOT_OK = ("stale", "offline", "fault")


@dataclass(frozen=True)
class Gap:
    """Frames ``first..last`` (inclusive) of ``joint`` that are not measurements."""

    joint: str
    dofs: tuple[str, ...]
    first: int
    last: int
    cause: str  # "nan" or "stale: channel, …"

    def span(self, times: Array) -> tuple[float, float]:
        return float(times[self.first]), float(times[self.last])


def _runs(mask: npt.NDArray[np.bool_]) -> list[tuple[int, int]]:
    """(first, last) of each run of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))


def joint_dofs(skeleton: Skeleton, dofs: list[str]) -> dict[str, list[int]]:
    """Joint → indices into ``dofs`` of its dofs (joints without a dof in the take left out)."""
    index = {d: i for i, d in enumerate(dofs)}
    out: dict[str, list[int]] = {}
    for spec in skeleton.joints:
        cols = [index[d] for d, _, _ in spec.dofs() if d in index]
        if cols:
            out[spec.name] = cols
    return out


def channel_joints(config_text: str | None, skeleton: Skeleton) -> dict[str, set[str]]:
    """Channel → joints it drives, from the take's config (bindings, IK goals and chains)."""
    if not config_text:
        return {}
    try:
        cfg = tomllib.loads(config_text)
    except tomllib.TOMLDecodeError:
        return {}
    names = set(skeleton.names)
    ik_table = cfg.get("ik")
    ik: dict[str, Any] = ik_table if isinstance(ik_table, dict) else {}
    goals = {g.get("name"): g for g in ik.get("goals", []) if isinstance(g, dict)}
    chains = [c for c in ik.get("chains", []) if isinstance(c, dict)]

    def chain_joints(root: Any, tip: Any) -> set[str]:
        if tip not in names:
            return set()
        out, j = set(), skeleton.index[str(tip)]
        while j >= 0:
            out.add(skeleton.names[j])
            if skeleton.names[j] == root:
                break
            j = skeleton.parents[j]
        return out if root in out else {str(tip)}

    result: dict[str, set[str]] = {}
    for b in cfg.get("bindings", []):
        if not isinstance(b, dict) or not isinstance(b.get("channel"), str):
            continue
        target = str(b.get("target", ""))
        head, _, rest = target.partition(".")
        joints: set[str] = set()
        if head in names:
            joints.add(head)
        elif head == "ik":
            goal = rest.partition(".")[0]
            g = goals.get(goal, {})
            if g.get("joint") in names:
                joints.add(str(g["joint"]))
            for c in chains:
                if c.get("goal") == goal:
                    joints |= chain_joints(c.get("root"), c.get("tip"))
        if joints:
            result.setdefault(b["channel"], set()).update(joints)
    return result


def _stale_masks(take: Take, known: set[str]) -> dict[str, npt.NDArray[np.bool_]]:
    """Channel → per frame: not fresh (from the frames and the device health events)."""
    n = len(take.times)
    masks: dict[str, npt.NDArray[np.bool_]] = {}
    for i, frame in enumerate(take.frames[:n]):
        if frame is None:
            continue
        names, stale = frame
        for k in stale:
            if 0 <= k < len(names):
                masks.setdefault(names[k], np.zeros(n, bool))[i] = True
    # Device health: a device not ok from its event until it is ok again.
    channels = set(take.raw.names) | set(masks) | known
    for f in take.frames:
        if f is not None:
            channels |= set(f[0])
    health = sorted(
        (float(e["t"]), e["data"].get("device"), e["data"].get("health"))
        for e in take.events
        if e.get("kind") == "health" and isinstance(e.get("data"), dict)
    )
    since: dict[str, float] = {}
    spans: list[tuple[str, float, float]] = []
    for t, dev, h in health:
        if h in NOT_OK and dev not in since:
            since[dev] = t
        elif h not in NOT_OK and dev in since:
            spans.append((dev, since.pop(dev), t))
    spans += [(dev, t0, np.inf) for dev, t0 in since.items()]
    for dev, t0, t1 in spans:
        sel = (take.times >= t0) & (take.times < t1)
        if not sel.any():
            continue
        for c in channels:
            if c.startswith(f"{dev}/"):
                masks.setdefault(c, np.zeros(n, bool))[sel] = True
    return masks


def find_gaps(take: Take, include_stale: bool = True) -> list[Gap]:
    """Every gap of every joint, in frame order per joint."""
    skeleton = take.skeleton()
    cols = joint_dofs(skeleton, take.dofs)
    n = len(take.times)
    bad: dict[str, npt.NDArray[np.bool_]] = {}
    why: dict[str, list[tuple[npt.NDArray[np.bool_], str]]] = {}
    for joint, c in cols.items():
        nan = np.any(~np.isfinite(take.q[:, c]), axis=1)
        bad[joint] = nan.copy()
        why[joint] = [(nan, "nan")]
    if include_stale:
        drives = channel_joints(take.header.get("config"), skeleton)
        for channel, mask in _stale_masks(take, set(drives)).items():
            for joint in drives.get(channel, ()):
                if joint in bad:
                    bad[joint] |= mask
                    why[joint].append((mask, channel))
    gaps = []
    for joint, mask in bad.items():
        for first, last in _runs(mask[:n]):
            causes = [c for m, c in why[joint] if m[first : last + 1].any()]
            stale = [c for c in causes if c != "nan"]
            cause = "nan" if not stale else "stale: " + ", ".join(sorted(stale))
            if "nan" in causes and stale:
                cause = "nan, " + cause
            dofs = tuple(take.dofs[i] for i in cols[joint])
            gaps.append(Gap(joint, dofs, first, last, cause))
    return gaps


def _end_velocity(t: Array, y: Array, idx: list[int], inner: int) -> Array:
    """Velocity at ``idx[0]`` (an anchor) from it and its good neighbours ``idx[1:]``."""
    if len(idx) >= 3:  # second-order one-sided difference (exact for a parabola)
        t0, t1, t2 = t[idx[0]], t[idx[1]], t[idx[2]]
        y0, y1, y2 = y[idx[0]], y[idx[1]], y[idx[2]]
        h1, h2 = t1 - t0, t2 - t0
        return np.asarray((y1 * h2**2 - y2 * h1**2 - y0 * (h2**2 - h1**2)) / (h1 * h2 * (h2 - h1)))
    if len(idx) == 2:
        return np.asarray((y[idx[1]] - y[idx[0]]) / (t[idx[1]] - t[idx[0]]))
    return np.asarray(np.zeros_like(y[idx[0]]), dtype=float)


def _hermite(u: Array, h: float, p0: Array, m0: Array, p1: Array, m1: Array) -> Array:
    u = u[:, None]
    u2, u3 = u * u, u * u * u
    return np.asarray(
        (2 * u3 - 3 * u2 + 1) * p0
        + (u3 - 2 * u2 + u) * h * m0
        + (-2 * u3 + 3 * u2) * p1
        + (u3 - u2) * h * m1
    )


def _anchors(good: npt.NDArray[np.bool_], first: int, last: int) -> tuple[list[int], list[int]]:
    """Good frames before (nearest first) and after the gap: up to three each side."""
    before = [i for i in range(first - 1, max(first - 4, -1), -1) if good[i]]
    after = [i for i in range(last + 1, min(last + 4, len(good))) if good[i]]
    # Only the contiguous good run next to the gap counts.
    before = [i for k, i in enumerate(before) if i == first - 1 - k]
    after = [i for k, i in enumerate(after) if i == last + 1 + k]
    return before, after


def fill_gap(
    t: Array, values: Array, good: npt.NDArray[np.bool_], first: int, last: int, order: str
) -> Array:
    """Filled values ``(last-first+1, k)`` for one joint's columns ``values (n, k)``.

    ``order``: a ball/free joint's Euler order for its rotation columns (which are
    then the last three, radians), ``""`` for per-column filling.
    """
    before, after = _anchors(good, first, last)
    if not before and not after:
        raise TakeError("no good frame to anchor on")
    tt = t[first : last + 1]
    if not before or not after:  # at an end: hold the one anchor
        a = before[0] if before else after[0]
        return np.repeat(values[a : a + 1], len(tt), axis=0)
    a, b = before[0], after[0]
    h = float(t[b] - t[a])
    u = (tt - t[a]) / h
    rev = before  # velocity at a from the frames before it
    out = np.empty((len(tt), values.shape[1]))
    lin_cols = list(range(values.shape[1] - 3)) if order else list(range(values.shape[1]))
    if lin_cols:
        y = values[:, lin_cols]
        out[:, lin_cols] = _hermite(
            u, h, y[a], _end_velocity(t, y, rev, a), y[b], _end_velocity(t, y, after, b)
        )
    if order:
        e = values[:, -3:]
        idx = sorted(set(rev + after))
        qs = hemisphere_continuous(from_euler(e[idx], order))
        q_of = dict(zip(idx, qs))
        base_inv = qcurve.conj(q_of[a])
        logs = {i: qcurve.log(qcurve.mul(base_inv, q_of[i])) for i in idx}
        lt = t.copy()
        ly = np.zeros((len(t), 3))
        for i, v in logs.items():
            ly[i] = v
        m0 = _end_velocity(lt, ly, rev, a)
        m1 = _end_velocity(lt, ly, after, b)
        v = _hermite(u, h, ly[a], m0, ly[b], m1)
        q = qcurve.mul(q_of[a], qcurve.exp(v))
        # Continuous with the anchors: near the linear blend of their angles.
        near = e[a] + (e[b] - e[a]) * u[:, None]
        out[:, -3:] = to_euler(q, order, near)
    return out


def fill_take(take: Take, gaps: list[Gap]) -> Array:
    """The take's joints with every gap filled (a copy)."""
    skeleton = take.skeleton()
    cols = joint_dofs(skeleton, take.dofs)
    q = np.array(take.q, dtype=float)
    by_joint: dict[str, list[Gap]] = {}
    for g in gaps:
        by_joint.setdefault(g.joint, []).append(g)
    for joint, js in by_joint.items():
        spec = skeleton.joints[skeleton.index[joint]]
        c = cols[joint]
        kinds = [k for d, k, _ in spec.dofs() if d in take.dofs]
        ball = spec.kind in (JointKind.BALL, JointKind.FREE)
        rot3 = ball and kinds[-3:] == [DofKind.ROTATION] * 3 and len(c) >= 3
        good = np.ones(len(q), bool)
        for g in js:
            good[g.first : g.last + 1] = False
        if not good.any():
            raise TakeError(f"{joint}: no good frame to anchor on")
        values = q[:, c]
        if rot3:
            # Unwrapped angles (bridged across the gaps first): a ±180° flip is
            # no motion to interpolate; shifted back by whole turns below.
            for k in range(len(c) - 3, len(c)):
                values[~good, k] = np.interp(take.times[~good], take.times[good], values[good, k])
            values[:, -3:] = np.unwrap(values[:, -3:], axis=0)
        turns = q[:, c] - values  # whole turns where good
        for g in js:
            try:
                filled = fill_gap(
                    take.times, values, good, g.first, g.last, spec.order if rot3 else ""
                )
            except TakeError as exc:
                raise TakeError(f"{joint}: {exc}") from None
            a = g.first - 1 if g.first > 0 and good[g.first - 1] else min(g.last + 1, len(q) - 1)
            q[g.first : g.last + 1, c] = filled + turns[a]
    return q


def check_max_gap(gaps: list[Gap], times: Array, max_gap_s: float, start: float) -> None:
    """Refuse (one line) a gap longer than ``max_gap_s``: the spline would invent motion."""
    for g in gaps:
        a, b = _gap_bounds(g, times)
        if b - a > max_gap_s:
            raise TakeError(
                f"{g.joint}: gap t {times[g.first] - start:.3f}–{times[g.last] - start:.3f} s "
                f"({b - a:.3f} s, {g.cause}) is longer than --max-gap {max_gap_s:g} s"
            )


def _gap_bounds(g: Gap, times: Array) -> tuple[float, float]:
    """The time without a measurement: from the first missing frame to the first good
    frame after it (one frame time past the last missing one at the take's end)."""
    dt = float(np.median(np.diff(times))) if len(times) > 1 else 0.0
    b = times[g.last + 1] if g.last + 1 < len(times) else times[g.last] + dt
    return float(times[g.first]), float(b)


class GapTooLong(TakeError):
    """A gap over ``--max-gap``: the command refuses the take (exit 2)."""


def fill_file(source: Path, out: Path, max_gap_s: float, *, stale: bool = True) -> dict[str, Any]:
    """``puppet take fill``: the filled take at ``out`` and what was filled."""
    from puppet.take.reader import read_take
    from puppet.take.rewrite import rewrite_solved

    take = read_take(source)
    if len(take.times) == 0:
        raise TakeError(f"{source}: no solved frames to fill")
    gaps = find_gaps(take, include_stale=stale)
    try:
        check_max_gap(gaps, take.times, max_gap_s, take.start)
    except TakeError as exc:
        raise GapTooLong(f"{source}: {exc}") from None
    q = fill_take(take, gaps)
    events = []
    spans = []
    for g in gaps:
        t0, t1 = g.span(take.times)
        data = {"joint": g.joint, "dofs": list(g.dofs), "t0": t0, "t1": t1, "cause": g.cause,
                "frames": g.last - g.first + 1}  # fmt: skip
        events.append((t0, "fill", data))
        spans.append({**data, "t0": t0 - take.start, "t1": t1 - take.start})
    path = rewrite_solved(
        take, q, out, events=events, extra={"filled": {"gaps": len(gaps), "max_gap_s": max_gap_s}}
    )
    frames = sum(g.last - g.first + 1 for g in gaps)
    joints = len({g.joint for g in gaps})
    text = f"{path}: filled {len(gaps)} gaps ({frames} joint-frames) on {joints} joints"
    return {"path": str(path), "gaps": spans, "text": text}

"""Bake a take's solved joints into reduced keys, and write them out.

Rotations are bounded by the joint's rotation angle: a ball (or free) joint's
error at a frame is the angle between its recorded orientation and the one
its three reduced Euler curves give (quaternion distance), a hinge's is its
angle error. The world joint positions' error (FK of recorded and reduced
joints, millimetres for a rig in metres) is measured and reported beside it. Each Euler dof is first fitted within the tolerance; a joint
whose combined error exceeds it gets its dofs refitted tighter, down to a
third of the tolerance, where the bound holds by the triangle inequality
(the rotation metric is bi-invariant, so three per-axis errors add at most).
Every bound is checked on every frame, never assumed.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from puppet.anim.quat import angle_between, from_euler
from puppet.anim.reduce import Keys, Reduction, reduce_channel, reduce_channels, reduce_group
from puppet.errors import TakeError
from puppet.progress import progress
from puppet.rig.fk import ForwardKinematics
from puppet.rig.pose import Pose
from puppet.rig.skeleton import DofKind, JointKind, Skeleton
from puppet.take.reader import Take

TIGHTEN_ROUNDS = 8  # refits before a joint falls back to a third of the tolerance
LINEAR_MARGIN = 0.995  # the first-order angle a ball joint is keyed against, below the bound


@dataclass(frozen=True)
class TakeReduction:
    """Rotation dofs reduced in degrees, translation dofs in metres."""

    rotations: Reduction  # errors per Euler dof
    translations: Reduction
    rotation_dofs: tuple[str, ...]
    max_err_deg: float  # per joint: rotation angle (ball) or angle (hinge), every frame
    rms_err_deg: float
    joint_err_deg: dict[str, float]  # worst angle error per rotating joint
    err_samples: int  # joint-frames behind rms_err_deg
    max_err_mm: float = 0.0  # worst world joint position error (FK of both), every frame

    @property
    def keys(self) -> dict[str, Keys]:
        return {**self.rotations.keys, **self.translations.keys}

    @property
    def n_keys(self) -> int:
        return self.rotations.n_keys + self.translations.n_keys

    @property
    def samples(self) -> int:
        return self.rotations.samples + self.translations.samples

    def summary(self) -> dict[str, float | int]:
        """The ``puppet take reduce --json`` object."""
        return {
            "keys": self.n_keys,
            "samples": self.samples,
            "ratio": self.samples / max(self.n_keys, 1),
            "max_err_deg": self.max_err_deg,
            "rms_err_deg": self.rms_err_deg,
            "max_err_mm": self.max_err_mm,
        }

    def values_rad(self, name: str, times: np.ndarray) -> np.ndarray:
        """A dof's reduced curve at ``times``, in the take's units (rad / m)."""
        v = self.keys[name].curve()(times)
        return np.radians(v) if name in self.rotation_dofs else v


def rotation_groups(skeleton: Skeleton, dofs: list[str]) -> list[tuple[str, str, list[str]]]:
    """(joint, order, rotation dofs in order) for every joint whose rotation dofs are all in ``dofs``.

    ``order`` is the ball/free joint's Euler order, ``""`` for a hinge.
    """
    present = set(dofs)
    groups = []
    for spec in skeleton.joints:
        rot = [d for d, kind, _ in spec.dofs() if kind is DofKind.ROTATION]
        if not rot or not all(d in present for d in rot):
            continue
        order = spec.order if spec.kind in (JointKind.BALL, JointKind.FREE) else ""
        groups.append((spec.name, order, rot))
    return groups


def _axis_rotations(axis: int, angles: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(n, 3, 3)`` about a coordinate axis (right-handed)."""
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros((len(angles), 3, 3))
    i, j = (axis + 1) % 3, (axis + 2) % 3  # cyclic: y turns z towards x
    out[:, axis, axis] = 1.0
    out[:, i, i] = c
    out[:, j, j] = c
    out[:, j, i] = s
    out[:, i, j] = -s
    return out


def angle_metric(order: str, recorded_deg: np.ndarray) -> np.ndarray:
    """Per frame ``(n, 3, 3)``: Euler errors (deg) → the joint's error rotation vector (deg).

    For ``R = R1(a)·R2(b)·R3(c)`` a small error ``(da, db, dc)`` turns the
    joint by ``da·x1 + db·R1 x2 + dc·R1 R2 x3`` (``x_k`` the axes): its length
    is the rotation angle to first order.
    """
    n = len(recorded_deg)
    axes = ["xyz".index(a) for a in order]
    rad = np.radians(recorded_deg)
    m = np.zeros((n, 3, 3))
    frame = np.tile(np.eye(3), (n, 1, 1))
    for k, ax in enumerate(axes):
        m[:, :, k] = frame[:, :, ax]
        frame = frame @ _axis_rotations(ax, rad[:, k])
    return m


def joint_angle_error(order: str, recorded_deg: np.ndarray, reduced_deg: np.ndarray) -> np.ndarray:
    """Per frame, degrees: the rotation between recorded and reduced Euler angles ``(n, k)``."""
    if not order:
        return np.asarray(np.abs(reduced_deg[:, 0] - recorded_deg[:, 0]))
    a = from_euler(np.radians(recorded_deg), order)
    b = from_euler(np.radians(reduced_deg), order)
    return np.asarray(np.degrees(angle_between(a, b)))


def reduce_take(
    take: Take, tolerance_deg: float, tolerance_m: float = 0.001, error: str = "angle"
) -> TakeReduction:
    """Keys for every dof. ``error="angle"`` bounds each joint's rotation angle
    (and, as a consequence, each Euler dof); ``"dof"`` bounds each Euler dof only."""
    if error not in ("angle", "dof"):
        raise TakeError(f"error {error!r}: use 'angle' or 'dof'")
    if len(take.times) == 0:
        raise TakeError(f"{take.path}: no solved frames to reduce")
    skeleton = take.skeleton()
    rot: dict[str, np.ndarray] = {}
    trans: dict[str, np.ndarray] = {}
    for i, name in enumerate(take.dofs):
        column = take.q[:, i]
        if skeleton.dof_kind[skeleton.dof_index[name]] == DofKind.ROTATION:
            # Unwrap: a ±180° Euler flip is the same rotation, not a jump to fit.
            rot[name] = np.degrees(np.unwrap(column))
        else:
            trans[name] = column
    t = take.times
    groups = rotation_groups(skeleton, list(rot))
    # A ball joint's dofs are keyed together (below); the others one by one.
    together = {n for _, order, names in groups if order and error == "angle" for n in names}
    alone = {n: y for n, y in rot.items() if n not in together}
    rotations = reduce_channels(t, alone, dict.fromkeys(alone, tolerance_deg))
    translations = reduce_channels(t, trans, dict.fromkeys(trans, tolerance_m))
    grouped = {n for _, _, names in groups for n in names}
    groups += [(n, "", [n]) for n in rot if n not in grouped]  # a dof without its joint's others
    changed = False
    keys = dict(rotations.keys)
    joint_err: dict[str, float] = {}
    sq = 0.0
    count = 0
    for joint, order, names in progress(groups, "reducing", unit="joint"):
        if error == "dof":
            order = ""  # each dof on its own, as the per-dof reduction measured it
        recorded = np.column_stack([rot[n] for n in names])
        tol = np.full(len(t), tolerance_deg)  # per frame, shared by the joint's dofs
        metric = angle_metric(order, recorded) if order and error == "angle" else None
        if metric is not None:
            # The joint's dofs keyed against its rotation angle (first order), then checked.
            for n, k in zip(names, reduce_group(t, recorded, tol * LINEAR_MARGIN, metric)):
                keys[n] = k
            changed = True
        for round_ in range(TIGHTEN_ROUNDS + 2):
            reduced = np.column_stack([keys[n].curve()(t) for n in names])
            errs = (
                np.abs(reduced - recorded)
                if not order
                else joint_angle_error(order, recorded, reduced)[:, None]
            )
            worst = float(errs.max())
            if worst <= tolerance_deg or round_ == TIGHTEN_ROUNDS + 1:
                break
            bad = errs[:, 0] > tolerance_deg
            if round_ < TIGHTEN_ROUNDS:
                # Tighter by the overshoot around the frames that overshoot (the
                # segments through them refit), never below a third.
                near = np.flatnonzero(bad)[:, None] + np.arange(-2, 3)
                near = np.unique(np.clip(near, 0, len(t) - 1))
                tol[near] = np.maximum(tol[near] * 0.9 * tolerance_deg / worst, tolerance_deg / 3)
            else:  # a third everywhere: the bound then holds at every frame
                tol = np.minimum(tol, tolerance_deg / 3)
            if metric is not None and round_ < TIGHTEN_ROUNDS:
                for n, k in zip(names, reduce_group(t, recorded, tol * LINEAR_MARGIN, metric)):
                    keys[n] = k
            else:
                for n in names:
                    keys[n] = reduce_channel(t, rot[n], tol)
            changed = True
        joint_err[joint] = worst
        sq += float(np.sum(errs**2))
        count += errs.size
    if changed or together:
        rotations = _measured(t, rot, keys)
    red = TakeReduction(
        rotations,
        translations,
        tuple(rot),
        max(joint_err.values(), default=0.0),
        float(np.sqrt(sq / count)) if count else 0.0,
        joint_err,
        count,
    )
    reduced_q = np.column_stack([red.values_rad(d, t) for d in take.dofs])
    gap = world_positions(skeleton, take.q) - world_positions(skeleton, reduced_q)
    mm = 1000.0 * float(np.max(np.linalg.norm(gap, axis=-1), initial=0.0))
    return dataclasses.replace(red, max_err_mm=mm)


def world_positions(skeleton: Skeleton, q: np.ndarray) -> np.ndarray:
    """World joint positions ``(frames, joints, 3)`` of joint values ``(frames, dofs)`` (FK)."""
    pose, fk = Pose(skeleton), ForwardKinematics(skeleton)
    out = np.empty((len(q), skeleton.n_joints, 3))
    for i, row in enumerate(q):
        np.copyto(pose.q, row)
        fk.compute(pose)
        out[i] = pose.world[:, :3, 3]
    return out


def _measured(t: np.ndarray, columns: dict[str, np.ndarray], keys: dict[str, Keys]) -> Reduction:
    """A Reduction of given keys with their per-dof errors measured on the samples."""
    worst = 0.0
    sq = 0.0
    count = 0
    for name, y in columns.items():
        err = np.abs(keys[name].curve()(t) - y)
        worst = max(worst, float(err.max()))
        sq += float(np.sum(err**2))
        count += len(y)
    return Reduction(dict(keys), count, worst, float(np.sqrt(sq / count)) if count else 0.0)


def keys_to_json(red: TakeReduction, start: float = 0.0) -> dict[str, Any]:
    """Keys as JSON; key times in seconds from ``start`` (the take's first frame)."""
    channels = {}
    for name, k in red.keys.items():
        channels[name] = {
            "unit": "deg" if name in red.rotation_dofs else "m",
            "times": (k.times - start).tolist(),
            "values": k.values.tolist(),
            "in_tangents": k.in_tangents.tolist(),
            "out_tangents": k.out_tangents.tolist(),
        }
    return {
        "interpolation": "hermite",
        "tangents": "units per second",
        "times": "seconds from the take's first frame",
        "start_time": start,
        "channels": channels,
    }


def write_keys(red: TakeReduction, path: Path, start: float = 0.0) -> None:
    """The keys file of ``puppet take reduce --out keys.json`` (times from ``start``)."""
    path.write_text(json.dumps({"summary": red.summary(), **keys_to_json(red, start)}, indent=1))

"""Skeleton: the joint tree, its degrees of freedom and their limits. Immutable.

Conventions: Y up, metres, radians inside (degrees only in config files).
A joint's local transform is ``T(offset) · T(translation dofs) · R(rotation dofs)``
where rotation dofs are applied in the joint's ``order`` as written, left to
right (BVH's channel order: ``"zxy"`` means ``Rz · Rx · Ry``).

Degree-of-freedom names: a hinge or prismatic joint's only dof is the joint's
name; a ball joint's are ``<joint>.x|y|z``; a free joint (a root that moves)
adds ``<joint>.tx|ty|tz``.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from puppet.errors import ConfigError


class JointKind(enum.Enum):
    HINGE = "hinge"
    BALL = "ball"
    PRISMATIC = "prismatic"
    FIXED = "fixed"
    FREE = "free"


class DofKind(enum.IntEnum):
    ROTATION = 0
    TRANSLATION = 1


_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}


@dataclass(frozen=True)
class JointSpec:
    """One joint as declared (radians and metres)."""

    name: str
    parent: str | None
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kind: JointKind = JointKind.FIXED
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    order: str = "zxy"
    limits: tuple[tuple[float, float], ...] = ()  # one (lower, upper) per dof; empty = free
    rest: tuple[float, ...] = ()  # one value per dof; empty = zeros
    tags: tuple[str, ...] = field(default=())

    def dofs(self) -> list[tuple[str, DofKind, tuple[float, float, float]]]:
        """(dof name, kind, axis) in the order they are applied."""
        if self.kind is JointKind.HINGE:
            return [(self.name, DofKind.ROTATION, _unit(self.axis))]
        if self.kind is JointKind.PRISMATIC:
            return [(self.name, DofKind.TRANSLATION, _unit(self.axis))]
        rot = [(f"{self.name}.{a}", DofKind.ROTATION, _AXES[a]) for a in self.order]
        if self.kind is JointKind.BALL:
            return rot
        if self.kind is JointKind.FREE:
            trans = [(f"{self.name}.t{a}", DofKind.TRANSLATION, _AXES[a]) for a in "xyz"]
            return trans + rot
        return []


def _unit(v: Sequence[float]) -> tuple[float, float, float]:
    n = math.sqrt(sum(c * c for c in v))
    if n == 0:
        raise ValueError("zero-length axis")
    return (v[0] / n, v[1] / n, v[2] / n)


class Skeleton:
    """The immutable joint tree with flat dof arrays for vectorised kinematics.

    Joints are stored parents-first. Arrays (read-only):
    ``parents`` (n_joints,), ``offsets`` (n_joints, 3), ``dof_joint`` (n_dofs,),
    ``dof_kind`` (n_dofs,), ``dof_axis`` (n_dofs, 3), ``lower`` / ``upper`` /
    ``rest_q`` (n_dofs,); ``dof_slices[j]`` is joint j's slice of ``q``.
    """

    def __init__(self, joints: Sequence[JointSpec]) -> None:
        ordered = _parents_first(joints)
        self.joints: tuple[JointSpec, ...] = tuple(ordered)
        self.names: tuple[str, ...] = tuple(j.name for j in ordered)
        self.index: dict[str, int] = {n: i for i, n in enumerate(self.names)}
        self.parents = np.array(
            [-1 if j.parent is None else self.index[j.parent] for j in ordered], dtype=np.intp
        )
        self.offsets = np.array([j.offset for j in ordered], dtype=float).reshape(-1, 3)
        dof_names: list[str] = []
        dof_joint: list[int] = []
        dof_kind: list[int] = []
        dof_axis: list[tuple[float, float, float]] = []
        lower: list[float] = []
        upper: list[float] = []
        rest: list[float] = []
        slices: list[slice] = []
        for ji, j in enumerate(ordered):
            dofs = j.dofs()
            start = len(dof_names)
            if j.limits and len(j.limits) != len(dofs):
                raise ValueError(f"joint {j.name!r}: {len(dofs)} dofs but {len(j.limits)} limits")
            if j.rest and len(j.rest) != len(dofs):
                raise ValueError(
                    f"joint {j.name!r}: {len(dofs)} dofs but {len(j.rest)} rest values"
                )
            for k, (name, kind, axis) in enumerate(dofs):
                dof_names.append(name)
                dof_joint.append(ji)
                dof_kind.append(int(kind))
                dof_axis.append(axis)
                lo, hi = j.limits[k] if j.limits else (-math.inf, math.inf)
                if lo > hi:
                    raise ValueError(f"dof {name!r}: lower limit above upper")
                lower.append(lo)
                upper.append(hi)
                r = j.rest[k] if j.rest else 0.0
                rest.append(min(max(r, lo), hi))
            slices.append(slice(start, len(dof_names)))
        self.dof_names: tuple[str, ...] = tuple(dof_names)
        self.dof_index: dict[str, int] = {n: i for i, n in enumerate(dof_names)}
        self.dof_joint = np.array(dof_joint, dtype=np.intp)
        self.dof_kind = np.array(dof_kind, dtype=np.intp)
        self.dof_axis = np.array(dof_axis, dtype=float).reshape(-1, 3)
        self.lower = np.array(lower, dtype=float)
        self.upper = np.array(upper, dtype=float)
        self.rest_q = np.array(rest, dtype=float)
        self.dof_slices: tuple[slice, ...] = tuple(slices)
        depth = np.zeros(len(ordered), dtype=np.intp)
        for i, p in enumerate(self.parents):
            depth[i] = 0 if p < 0 else depth[p] + 1
        self.depth = depth
        self.levels: tuple[np.ndarray, ...] = tuple(
            np.flatnonzero(depth == d) for d in range(int(depth.max(initial=0)) + 1)
        )
        self.children: tuple[tuple[int, ...], ...] = tuple(
            tuple(int(c) for c in np.flatnonzero(self.parents == i)) for i in range(len(ordered))
        )
        for arr in (
            self.parents,
            self.offsets,
            self.dof_joint,
            self.dof_kind,
            self.dof_axis,
            self.lower,
            self.upper,
            self.rest_q,
            self.depth,
        ):
            arr.setflags(write=False)

    @property
    def n_joints(self) -> int:
        return len(self.names)

    @property
    def n_dofs(self) -> int:
        return len(self.dof_names)

    def joint(self, name: str) -> JointSpec:
        return self.joints[self.index[name]]

    def chain(self, root: str, tip: str) -> list[int]:
        """Joint indices from ``root`` down to ``tip`` (inclusive)."""
        path = [self.index[tip]]
        while self.names[path[-1]] != root:
            parent = int(self.parents[path[-1]])
            if parent < 0:
                raise ValueError(f"{root!r} is not an ancestor of {tip!r}")
            path.append(parent)
        return path[::-1]

    def clamp(self, q: np.ndarray) -> None:
        """Enforce joint limits in place."""
        # maximum/minimum with out=: np.clip's Python wrapper costs several µs a call
        np.maximum(q, self.lower, out=q)
        np.minimum(q, self.upper, out=q)

    def __repr__(self) -> str:
        return f"Skeleton({self.n_joints} joints, {self.n_dofs} dofs)"


def _parents_first(joints: Sequence[JointSpec]) -> list[JointSpec]:
    by_name: dict[str, JointSpec] = {}
    for j in joints:
        if j.name in by_name:
            raise ValueError(f"duplicate joint name {j.name!r}")
        by_name[j.name] = j
    roots = [j for j in joints if j.parent is None]
    if not roots:
        raise ValueError("no root joint (a joint without parent)")
    for j in joints:
        if j.parent is not None and j.parent not in by_name:
            raise ValueError(f"joint {j.name!r}: unknown parent {j.parent!r}")
    out: list[JointSpec] = []
    placed: set[str] = set()
    pending = list(joints)
    while pending:
        progressed = [j for j in pending if j.parent is None or j.parent in placed]
        if not progressed:
            raise ValueError(f"joint cycle among {[j.name for j in pending]}")
        for j in progressed:
            out.append(j)
            placed.add(j.name)
        pending = [j for j in pending if j.name not in placed]
    return out


def skeleton_error(file: str, key: str, exc: ValueError) -> ConfigError:
    return ConfigError(file, key, "a valid joint tree", hint=str(exc))

"""The optional ``[[dynamics]]`` section: spring chains for secondary motion.

```toml
[[dynamics]]
name = "tail"
root = "tail_0"          # the first joint that swings (its parent drives it)
tip = "tail_4"           # the last particle: an end joint, not rotated
stiffness = 5.0          # N/m: pulls each bone toward its animated direction
drag = 0.1               # N·s/m: the medium's damping force −drag·v
mass = 0.05              # kg per particle
gravity_power = 9.81     # m/s²
gravity_dir = [0.0, -1.0, 0.0]
radius = 0.02            # m: each particle's hit radius against colliders
ground = 0.0             # world height of a ground plane (leave out for none)
substep_hz = 1000.0      # the fixed simulation rate, whatever the loop's
follow_parent = false    # true: each bone's pull turns with its simulated parent (VRM)

[[dynamics.colliders]]   # belongs to the chain above
joint = "pelvis"
shape = "capsule"        # sphere | capsule
offset = [0.0, 0.0, 0.0] # in the joint's frame (metres)
tail = [0.0, 0.3, 0.0]   # the capsule's other end, in the joint's frame
radius = 0.12
```
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

from puppet.config.schema import Where, array_of_tables, opt, parse, suggest
from puppet.rig.skeleton import JointKind, Skeleton

Vec3 = tuple[float, float, float]
SWINGING = (JointKind.BALL, JointKind.HINGE)


def _finite(where: Where, key: str, value: float | Vec3 | None) -> None:
    values = value if isinstance(value, tuple) else (value,)
    for k, v in enumerate(values):
        if v is not None and not math.isfinite(v):
            w = where.key(key)
            raise (w.index(k) if isinstance(value, tuple) else w).error("a finite number", v)


@dataclass(frozen=True)
class ColliderSpec:
    joint: str  # the collider rides on this joint (its animated pose)
    radius: float = opt(min=0.0, doc="metres")
    shape: Literal["sphere", "capsule"] = "sphere"
    offset: Vec3 = opt((0.0, 0.0, 0.0), doc="centre (capsule: one end), joint frame")  # noqa: RUF009
    tail: Vec3 | None = opt(None, doc="a capsule's other end, joint frame")  # noqa: RUF009

    def check(self, where: Where) -> None:
        for key in ("radius", "offset", "tail"):
            _finite(where, key, getattr(self, key))
        if self.shape == "capsule" and self.tail is None:
            raise where.key("tail").error("the capsule's other end [x, y, z]", "nothing")
        if self.shape == "sphere" and self.tail is not None:
            raise where.key("tail").error("no tail on a sphere (use shape = 'capsule')", self.tail)

    @property
    def end(self) -> Vec3:
        return self.offset if self.tail is None else self.tail


@dataclass(frozen=True)
class ChainSpec:
    name: str
    root: str  # the first joint that swings
    tip: str  # the last particle (not rotated)
    stiffness: float = opt(5.0, min=0.0, doc="N/m toward the animated bone direction")
    drag: float = opt(0.1, min=0.0, doc="N·s/m")
    mass: float = opt(0.05, min=1e-6, doc="kg per particle")
    gravity_power: float = opt(0.0, min=0.0, doc="m/s²")
    gravity_dir: Vec3 = (0.0, -1.0, 0.0)
    radius: float = opt(0.02, min=0.0, doc="particle hit radius (m)")
    ground: float | None = opt(None, doc="ground plane height (world y, m)")
    substep_hz: float = opt(1000.0, min=60.0, max=20000.0, doc="fixed simulation rate")
    follow_parent: bool = opt(False, doc="pull toward the animated direction the simulated "
                              "parent carries (VRM spring bones)")  # fmt: skip
    colliders: tuple[ColliderSpec, ...] = ()

    def check(self, where: Where) -> None:
        if not self.name or "." in self.name:
            raise where.key("name").error("a non-empty name without '.'", self.name)
        for key in ("stiffness", "drag", "mass", "gravity_power", "gravity_dir", "radius"):
            _finite(where, key, getattr(self, key))
        _finite(where, "ground", self.ground)
        if sum(c * c for c in self.gravity_dir) == 0.0:
            raise where.key("gravity_dir").error("a non-zero direction", self.gravity_dir)
        # The spring term is explicit: it is stable while ω·h stays below 1.
        omega_h = math.sqrt(self.stiffness / self.mass) / self.substep_hz
        if omega_h > 1.0:
            most = self.mass * self.substep_hz**2
            raise where.key("stiffness").error(
                f"at most {most:g} N/m for mass {self.mass:g} kg at {self.substep_hz:g} Hz",
                self.stiffness,
                "raise mass or substep_hz",
            )

    @property
    def gravity(self) -> Vec3:
        n = math.sqrt(sum(c * c for c in self.gravity_dir))
        g = self.gravity_power / n
        return (self.gravity_dir[0] * g, self.gravity_dir[1] * g, self.gravity_dir[2] * g)


@dataclass(frozen=True)
class DynamicsSection:
    """The validated ``[[dynamics]]`` array (what ``config.sections["dynamics"]`` holds)."""

    chains: tuple[ChainSpec, ...] = ()


def _joint(skeleton: Skeleton, name: str, where: Where) -> int:
    if name not in skeleton.index:
        raise where.error("a joint of the rig", name, suggest(name, skeleton.names))
    return skeleton.index[name]


def parse_dynamics_section(table: Any, where: Where, skeleton: Skeleton) -> DynamicsSection:
    """Validate ``[[dynamics]]``: each chain's keys, its joints, its colliders, unique names."""
    table = array_of_tables(table, where, "dynamics", single=True)
    chains: list[ChainSpec] = []
    seen: set[str] = set()
    used: dict[int, str] = {}
    for i, raw in enumerate(table):
        w = where.index(i)
        spec = parse(ChainSpec, raw, w)
        root = _joint(skeleton, spec.root, w.key("root"))
        tip = _joint(skeleton, spec.tip, w.key("tip"))
        try:
            path = skeleton.chain(spec.root, spec.tip)
        except ValueError:
            raise w.key("tip").error(f"a joint below root {spec.root!r}", spec.tip) from None
        if root == tip:
            raise w.key("tip").error("a joint below root (a chain has one bone or more)", spec.tip)
        for j in path[:-1]:
            joint = skeleton.joints[j]
            if joint.kind not in SWINGING:
                raise w.key("root" if j == root else "tip").error(
                    "a chain of ball or hinge joints (the tip may be any kind)",
                    f"{joint.name!r} is {joint.kind.value}",
                )
            if j in used:
                raise w.key("root").error(
                    "chains that share no swinging joint",
                    f"{joint.name!r} is also in chain {used[j]!r}",
                )
            used[j] = spec.name
        for k, c in enumerate(spec.colliders):
            _joint(skeleton, c.joint, w.key("colliders").index(k).key("joint"))
        if spec.name in seen:
            raise w.key("name").error("a unique name", spec.name)
        seen.add(spec.name)
        chains.append(spec)
    return DynamicsSection(tuple(chains))

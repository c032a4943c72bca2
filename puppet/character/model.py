"""A character read from a file: its joints, meshes, materials, blend shapes and VRM data.

Frames: the rig's own (metres, Y up, the character facing +Z, its left on +X).
Each reader converts its file's convention into it (VRM 0.x faces −Z, URDF is Z up).

Joints are *world-aligned*: a joint's frame at rest has the rig's axes and sits at
the joint's rest position, whatever the bone's orientation (or roll) in the file.
So a rig joint's offset is the difference of rest positions, ``q = 0`` is the
file's rest pose (T-pose, A-pose, …) and a joint's x/y/z dofs turn about the
rig's x/y/z axes as the character stands at rest: the same for every file.
A mesh follows its joints through ``bind`` matrices that carry a vertex from
the mesh's bind space into the joint's world-aligned rest frame:
``skin[k] = world[joints[k]] @ bind[k]``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from puppet.errors import ConfigError

#: File suffixes that a ``[rig] file`` reads as a character (anything else is a TOML rig).
CHARACTER_SUFFIXES = (".gltf", ".glb", ".vrm", ".urdf")

#: VRM expression groups that other expressions may block or blend (VRM 1.0 overrides).
BLINK_GROUP = ("blink", "blinkLeft", "blinkRight")
LOOK_AT_GROUP = ("lookUp", "lookDown", "lookLeft", "lookRight")
MOUTH_GROUP = ("aa", "ih", "ou", "ee", "oh")


class CharacterError(ConfigError):
    """A character file that cannot be read: names the file, the element and the problem."""


def bad(file: str | Path, element: str, expected: str, found: object = None) -> CharacterError:
    return CharacterError(str(file), element, expected, found)


def target_name(text: str) -> str:
    """A file's mesh or target name as one binding-target path segment."""
    return re.sub(r"[^A-Za-z0-9_\-]+", "_", text).strip("_") or "_"


@dataclass(frozen=True)
class CharacterJoint:
    """One rig joint from the file. ``rest`` is its frame at rest in the file (4×4, rig
    axes, rotation and uniform scale); the rig joint itself sits at ``rest[:3, 3]``."""

    name: str
    parent: int  # index into Character.joints; -1 for the root
    node: int  # the file's node (glTF) or link (URDF) index; -1 when synthesised
    rest: np.ndarray
    kind: str = "ball"
    axis: tuple[float, float, float] = (1.0, 0.0, 0.0)
    limits: tuple[tuple[float, float], ...] = ()  # degrees (metres for prismatic), per dof

    @property
    def position(self) -> np.ndarray:
        return self.rest[:3, 3]


@dataclass(frozen=True)
class Primitive:
    """One drawable triangle list. Vertex influences index the owning mesh's joint slots."""

    positions: np.ndarray  # (n, 3) float32, bind space
    indices: np.ndarray  # (m, 3) uint32
    normals: np.ndarray | None = None  # (n, 3)
    uv: np.ndarray | None = None  # (n, 2)
    colors: np.ndarray | None = None  # (n, 4)
    influences: np.ndarray | None = None  # (n, k) slots; None = all on slot 0
    weights: np.ndarray | None = None  # (n, k) float32
    morph_positions: np.ndarray | None = None  # (targets, n, 3)
    morph_normals: np.ndarray | None = None  # (targets, n, 3)
    material: int = -1


@dataclass(frozen=True)
class MeshInstance:
    """A mesh placed in the character: skinned to several joints or rigid on one."""

    name: str  # binding-target segment: shape.<name>.<target>
    node: int
    primitives: tuple[Primitive, ...]
    joints: np.ndarray  # (slots,) character joint per influence slot
    bind: np.ndarray  # (slots, 4, 4)
    target_names: tuple[str, ...] = ()
    weights: np.ndarray = field(default_factory=lambda: np.zeros(0))  # default morph weights
    mesh: int = -1  # the file's mesh index
    skinned: bool = False


@dataclass(frozen=True)
class Material:
    name: str = ""
    base_color: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    texture: int = -1  # index into Character.images
    uv_set: int = 0
    double_sided: bool = False
    alpha_mode: str = "OPAQUE"


@dataclass(frozen=True)
class Image:
    mime: str
    data: bytes


@dataclass(frozen=True)
class MorphBind:
    mesh: int  # index into Character.meshes
    target: int
    weight: float  # 0..1


@dataclass(frozen=True)
class Expression:
    """A VRM expression (1.0 names; 0.x presets are renamed): weights on morph targets."""

    name: str
    binds: tuple[MorphBind, ...]
    is_binary: bool = False
    override_blink: str = "none"  # none | block | blend
    override_look_at: str = "none"
    override_mouth: str = "none"
    preset: bool = True


@dataclass(frozen=True)
class RangeMap:
    input_max: float = 90.0  # degrees
    output_scale: float = 10.0  # degrees (bone type) or weight (expression type)


@dataclass(frozen=True)
class LookAt:
    """VRM lookAt: where the eyes are (offset from the head joint) and how gaze maps."""

    type: str  # bone | expression
    head: str  # joint the offset is relative to
    offset: tuple[float, float, float]
    horizontal_inner: RangeMap = RangeMap()
    horizontal_outer: RangeMap = RangeMap()
    vertical_down: RangeMap = RangeMap()
    vertical_up: RangeMap = RangeMap()
    left_eye: str = ""
    right_eye: str = ""


@dataclass(frozen=True)
class SpringCollider:
    """A VRM spring collider on a joint: a sphere, or a capsule from ``offset`` to ``tail``.

    Offsets are in the joint's world-aligned rest frame (rig axes, metres)."""

    joint: str
    radius: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tail: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class Spring:
    """A VRM spring chain for secondary motion, in the file's own units.

    ``joints`` run from the first swinging joint to the tail (the last one is
    not rotated). stiffness, drag, gravity are VRM's per-frame factors (see
    ``[[dynamics]]`` in docs/dynamics.md for how they become forces); values
    that VRM 1.0 gives per joint are averaged over the chain's bones."""

    name: str
    joints: tuple[str, ...]
    stiffness: float = 1.0
    drag: float = 0.4
    gravity: float = 0.0
    gravity_dir: tuple[float, float, float] = (0.0, -1.0, 0.0)  # rig frame
    hit_radius: float = 0.0
    colliders: tuple[int, ...] = ()  # indices into Character.spring_colliders


@dataclass(frozen=True)
class Character:
    path: Path
    format: str  # gltf | vrm0 | vrm1 | urdf
    joints: tuple[CharacterJoint, ...]
    meshes: tuple[MeshInstance, ...] = ()
    materials: tuple[Material, ...] = ()
    images: tuple[Image, ...] = ()
    humanoid: Mapping[str, str] = field(default_factory=dict)  # VRM human bone → joint name
    expressions: tuple[Expression, ...] = ()
    look_at: LookAt | None = None
    springs: tuple[Spring, ...] = ()
    spring_colliders: tuple[SpringCollider, ...] = ()
    conversion: np.ndarray = field(default_factory=lambda: np.eye(4))  # file frame → rig frame
    document: Mapping[str, Any] = field(default_factory=dict)  # the glTF JSON (for export)
    buffers: tuple[bytes, ...] = ()  # the glTF buffers' bytes (for export)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def shape_targets(self) -> dict[str, tuple[int, int]]:
        """``shape.<mesh>.<target>`` → (mesh, target index)."""
        found: dict[str, tuple[int, int]] = {}
        for m, mesh in enumerate(self.meshes):
            for t, name in enumerate(mesh.target_names):
                found.setdefault(f"shape.{mesh.name}.{name}", (m, t))
        return found

    def target_names(self) -> tuple[str, ...]:
        """What bindings may target: ``shape.<mesh>.<target>`` and ``expr.<name>``."""
        return tuple(self.binding_targets())

    def binding_targets(self) -> dict[str, float]:
        """Plain binding targets (0..1 weights) with their rest values."""
        found: dict[str, float] = {}
        for key, (m, t) in self.shape_targets().items():
            w = self.meshes[m].weights
            found[key] = float(w[t]) if t < len(w) else 0.0
        for e in self.expressions:
            found[f"expr.{e.name}"] = 0.0
        return found

    def morph_weights(self, values: Mapping[str, float]) -> list[np.ndarray]:
        """Each mesh's morph target weights from shape and expression target values.

        Expressions follow VRM 1.0: binary ones snap at 0.5, then an active
        expression that blocks (or blends) blink, lookAt or mouth scales those
        groups down, then each expression adds its binds; results clip to 0..1.
        """
        out = [np.array(m.weights, dtype=float, copy=True) for m in self.meshes]
        for i, mesh in enumerate(self.meshes):
            if len(out[i]) < len(mesh.target_names):
                out[i] = np.resize(
                    np.append(out[i], np.zeros(len(mesh.target_names))), len(mesh.target_names)
                )
        for key, (m, t) in self.shape_targets().items():
            if key in values:
                out[m][t] = values[key]
        weights: dict[str, float] = {}
        for e in self.expressions:
            w = float(np.clip(values.get(f"expr.{e.name}", 0.0), 0.0, 1.0))
            weights[e.name] = (1.0 if w > 0.5 else 0.0) if e.is_binary else w
        factor = {"blink": 1.0, "look_at": 1.0, "mouth": 1.0}
        for e in self.expressions:
            w = weights[e.name]
            for group, mode in (
                ("blink", e.override_blink),
                ("look_at", e.override_look_at),
                ("mouth", e.override_mouth),
            ):
                if mode == "block" and w > 0.0:
                    factor[group] = 0.0
                elif mode == "blend":
                    factor[group] *= 1.0 - w
        for e in self.expressions:
            w = weights[e.name]
            if e.name in BLINK_GROUP:
                w *= factor["blink"]
            elif e.name in LOOK_AT_GROUP:
                w *= factor["look_at"]
            elif e.name in MOUTH_GROUP:
                w *= factor["mouth"]
            if w:
                for b in e.binds:
                    out[b.mesh][b.target] += w * b.weight
        for arr in out:
            np.clip(arr, 0.0, 1.0, out=arr)
        return out


def is_character_rig(table: Any) -> bool:
    file = table.get("file") if isinstance(table, dict) else None
    return isinstance(file, str) and Path(file).suffix.lower() in CHARACTER_SUFFIXES

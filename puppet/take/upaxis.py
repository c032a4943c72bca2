"""Up axes for retargeting: their names, detection from a rest pose, the turn between two worlds.

Skeletons come Y up (puppet, BVH, glTF/VRM) or Z up (Blender, 3ds Max and
MotionBuilder exports, robots), now and then upside down. Each side of a
retarget has one of the six signed world axes as its up (``[retarget]
source_up`` / ``target_up``): named, or ``"auto"``, read off the rest pose.

Each world also has a forward, the one the usual conversion from Y up
(+Z forward) gives it: the smallest turn of +Y onto the up (Z up: −Y
forward, Blender's front; upside down −Y: a half turn about Z). The turn
from the source's world to the target's takes the source's up and forward
onto the target's, so a clip keeps its heading the way an exporter's axis
conversion keeps it.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from puppet.anim import rotbatch

Array = npt.NDArray[np.float64]

AXES: dict[str, tuple[float, float, float]] = {
    "y": (0.0, 1.0, 0.0),
    "z": (0.0, 0.0, 1.0),
    "x": (1.0, 0.0, 0.0),
    "-y": (0.0, -1.0, 0.0),
    "-z": (0.0, 0.0, -1.0),
    "-x": (-1.0, 0.0, 0.0),
}
UP_NAMES = ("auto", *AXES)
Y_UP = np.array(AXES["y"])

# the direction from the feet (else legs, else hips) to the head (else neck …) is up
TOPS = ("Head", "Neck", "UpperChest", "Chest", "Spine")
BOTTOMS = (
    ("LeftFoot", "RightFoot"),
    ("LeftLowerLeg", "RightLowerLeg"),
    ("LeftUpperLeg", "RightUpperLeg"),
    ("Hips",),
)
MAX_LEAN_DEG = 35.0  # a body leaning further from every axis is not standing along one


def up_vector(name: str) -> Array:
    """The unit vector of an axis name (``"y"``, ``"-z"`` …; not ``"auto"``)."""
    return np.array(AXES[name])


def axis_name(up: Array) -> str:
    """The name of the signed axis nearest ``up``."""
    return max(AXES, key=lambda n: float(np.dot(AXES[n], up)))


def detect_up(pos: Array, joint_of: Mapping[str, int]) -> tuple[Array, str]:
    """(up, "") for rest positions ``pos (joints, 3)`` of the mapped humanoid bones, snapped to
    the nearest axis; (+Y, why not) when the bones do not tell."""
    top = next((b for b in TOPS if b in joint_of), None)
    found = ([joint_of[b] for b in group if b in joint_of] for group in BOTTOMS)
    bottom = next((joints for joints in found if joints), None)
    if top is None or not bottom:
        return Y_UP.copy(), "no head, neck or spine, or no hips, legs or feet mapped"
    d = pos[joint_of[top]] - np.mean(pos[bottom], axis=0)
    n = float(np.linalg.norm(d))
    if n < 1e-6:
        return Y_UP.copy(), f"the {top} is where the hips/feet are at rest"
    up = up_vector(axis_name(d))
    lean = float(np.degrees(np.arccos(np.clip(up @ d / n, -1.0, 1.0))))
    if lean > MAX_LEAN_DEG:
        return Y_UP.copy(), f"the body leans {lean:.0f}° from every axis at rest"
    return up, ""


def world_frame(up: Array) -> Array:
    """The rotation taking the Y-up world (+Z forward) onto the world with this up."""
    if float(up @ Y_UP) < -0.5:  # upside down: a half turn about Z keeps +Z forward
        return rotbatch.principal(2, np.pi)
    return rotbatch.from_to(Y_UP, up)


def world_turn(source_up: Array, target_up: Array) -> Array:
    """The rotation taking the source world's up and forward onto the target world's.

    Both ups are signed axes, so the turn is a signed permutation: rounded, it is exact
    (the identity when the ups agree, and then the clip is passed on untouched)."""
    turn = world_frame(target_up) @ world_frame(source_up).T
    return np.asarray(np.round(turn), dtype=float)

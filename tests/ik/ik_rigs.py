"""Test rigs: a small humanoid with the demo's joint names, and a snake."""

from __future__ import annotations

import math

from puppet.rig.skeleton import JointKind, JointSpec, Skeleton

BALL = JointKind.BALL
HINGE = JointKind.HINGE
D = math.radians


def humanoid() -> Skeleton:
    """Y up, metres, faces +Z, its left is +X (as the demo rig)."""
    j = [
        JointSpec("pelvis", None, (0.0, 1.0, 0.0), JointKind.FREE),
        JointSpec("spine", "pelvis", (0.0, 0.1, 0.0), BALL, limits=((-D(30), D(30)),) * 3),
        JointSpec("chest", "spine", (0.0, 0.2, 0.0), BALL, limits=((-D(30), D(30)),) * 3),
        JointSpec("neck", "chest", (0.0, 0.2, 0.0), BALL, limits=((-D(40), D(40)),) * 3),
        JointSpec("head", "neck", (0.0, 0.1, 0.0), BALL, limits=((-D(60), D(60)),) * 3),
        JointSpec("jaw", "head", (0.0, 0.0, 0.05), HINGE, axis=(1.0, 0.0, 0.0)),
    ]
    for side, sx in (("l", 1.0), ("r", -1.0)):
        j += [
            JointSpec(
                f"clavicle_{side}",
                "chest",
                (sx * 0.05, 0.15, 0.0),
                HINGE,
                axis=(0.0, 0.0, 1.0),
                limits=((-D(20), D(20)),),
            ),
            JointSpec(
                f"shoulder_{side}",
                f"clavicle_{side}",
                (sx * 0.15, 0.0, 0.0),
                BALL,
                limits=((-D(170), D(170)),) * 3,
            ),
            JointSpec(
                f"elbow_{side}",
                f"shoulder_{side}",
                (sx * 0.28, 0.0, 0.0),
                HINGE,
                axis=(0.0, -sx, 0.0),
                limits=((0.0, D(150)),),
            ),  # flexes forward (+Z)
            JointSpec(
                f"wrist_{side}",
                f"elbow_{side}",
                (sx * 0.25, 0.0, 0.0),
                BALL,
                limits=((-D(60), D(60)),) * 3,
            ),
            JointSpec(
                f"hip_{side}",
                "pelvis",
                (sx * 0.1, -0.05, 0.0),
                BALL,
                limits=((-D(120), D(120)),) * 3,
            ),
            JointSpec(
                f"knee_{side}",
                f"hip_{side}",
                (0.0, -0.42, 0.0),
                HINGE,
                axis=(1.0, 0.0, 0.0),
                limits=((0.0, D(150)),),
            ),
            JointSpec(
                f"ankle_{side}",
                f"knee_{side}",
                (0.0, -0.42, 0.0),
                HINGE,
                axis=(1.0, 0.0, 0.0),
                limits=((-D(45), D(45)),),
            ),
        ]
    return Skeleton(j)


def snake(n: int = 10, length: float = 0.1) -> Skeleton:
    """n hinge joints alternating z and x axes, bones along +Y, then a fixed tip."""
    joints = [JointSpec("base", None, (0.0, 0.0, 0.0), JointKind.FIXED)]
    parent = "base"
    for i in range(n):
        axis = (0.0, 0.0, 1.0) if i % 2 == 0 else (1.0, 0.0, 0.0)
        name = f"j{i}"
        joints.append(
            JointSpec(
                name,
                parent,
                (0.0, length if i else 0.0, 0.0),
                HINGE,
                axis=axis,
                limits=((-D(90), D(90)),),
            )
        )
        parent = name
    joints.append(JointSpec("tip", parent, (0.0, length, 0.0), JointKind.FIXED))
    return Skeleton(joints)

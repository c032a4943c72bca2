"""A demo-like rig (the demo's joint names, Y up, facing +Z, left = +X) for viewer tests."""

from __future__ import annotations

import math

import pytest

from puppet.rig.skeleton import JointKind, JointSpec, Skeleton

BALL, HINGE = JointKind.BALL, JointKind.HINGE
X, Z = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)


def demo_like_joints() -> list[JointSpec]:
    j = [
        JointSpec("pelvis", None, (0.0, 1.0, 0.0), BALL),
        JointSpec("spine", "pelvis", (0.0, 0.12, 0.0), BALL),
        JointSpec("chest", "spine", (0.0, 0.2, 0.0), BALL),
        JointSpec("neck", "chest", (0.0, 0.18, 0.0), BALL),
        JointSpec("head", "neck", (0.0, 0.1, 0.0), BALL),
        JointSpec("jaw", "head", (0.0, 0.02, 0.06), HINGE, X),
    ]
    for side, sx in (("l", 1.0), ("r", -1.0)):
        j += [
            JointSpec(f"clavicle_{side}", "chest", (0.04 * sx, 0.14, 0.0), HINGE, Z),
            JointSpec(f"shoulder_{side}", f"clavicle_{side}", (0.14 * sx, 0.0, 0.0), BALL),
            JointSpec(f"elbow_{side}", f"shoulder_{side}", (0.27 * sx, 0.0, 0.0), HINGE, (0.0, 1.0, 0.0),
                      limits=((-math.radians(150), 0.0) if sx > 0 else (0.0, math.radians(150)),)),
            JointSpec(f"wrist_{side}", f"elbow_{side}", (0.25 * sx, 0.0, 0.0), BALL),
            JointSpec(f"hip_{side}", "pelvis", (0.1 * sx, -0.05, 0.0), BALL),
            JointSpec(f"knee_{side}", f"hip_{side}", (0.0, -0.43, 0.0), HINGE, X),
            JointSpec(f"ankle_{side}", f"knee_{side}", (0.0, -0.42, 0.0), HINGE, X),
        ]  # fmt: skip
    return j


@pytest.fixture(scope="session")
def skeleton() -> Skeleton:
    return Skeleton(demo_like_joints())

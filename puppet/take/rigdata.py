"""The rig as JSON for the take header, and back."""

from __future__ import annotations

import math
from typing import Any

from puppet.rig.skeleton import JointKind, JointSpec, Skeleton


def _num(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _back(x: float | None, default: float) -> float:
    return default if x is None else float(x)


def skeleton_to_dict(skeleton: Skeleton) -> dict[str, Any]:
    joints = []
    for j in skeleton.joints:
        joints.append(
            {
                "name": j.name,
                "parent": j.parent,
                "offset": list(j.offset),
                "kind": j.kind.value,
                "axis": list(j.axis),
                "order": j.order,
                "limits": [[_num(lo), _num(hi)] for lo, hi in j.limits],
                "rest": list(j.rest),
                "tags": list(j.tags),
            }
        )
    return {"joints": joints}


def skeleton_from_dict(data: dict[str, Any]) -> Skeleton:
    joints = []
    for j in data["joints"]:
        joints.append(
            JointSpec(
                name=j["name"],
                parent=j.get("parent"),
                offset=tuple(float(v) for v in j.get("offset", (0, 0, 0))),  # type: ignore[arg-type]
                kind=JointKind(j.get("kind", "fixed")),
                axis=tuple(float(v) for v in j.get("axis", (1, 0, 0))),  # type: ignore[arg-type]
                order=j.get("order", "zxy"),
                limits=tuple(
                    (_back(lo, -math.inf), _back(hi, math.inf)) for lo, hi in j.get("limits", ())
                ),
                rest=tuple(float(v) for v in j.get("rest", ())),
                tags=tuple(j.get("tags", ())),
            )
        )
    return Skeleton(joints)

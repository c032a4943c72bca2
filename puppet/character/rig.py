"""``[rig] file = "hero.glb"``: a character's joints as the rig, refined by ``[[rig.joints]]``.

Each ``[[rig.joints]]`` entry names a joint of the file and overrides its
``kind``, ``axis``, ``order``, ``limits`` or ``rest``; parents and offsets come
from the file. Axes are the rig's (the joint frames are world-aligned at rest).

A VRM's spring bones become ``[[dynamics]]`` chains (``springs = false`` in
``[rig]`` leaves them out); see :func:`spring_tables` for the units.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any

import numpy as np

from puppet.character import load_character
from puppet.character.model import Character
from puppet.config.model import JointConfig, RigConfig
from puppet.config.schema import Where, array_of_tables, parse, reject_unknown, suggest

RIG_KEYS = ("file", "name", "joints", "springs")
OVERRIDE_KEYS = ("name", "kind", "axis", "order", "limits", "rest")


def joint_tables(character: Character) -> list[dict[str, Any]]:
    """The file's joints as ``[[rig.joints]]`` tables (degrees, metres)."""
    out = []
    for j in character.joints:
        parent = character.joints[j.parent] if j.parent >= 0 else None
        pos = j.position - (parent.position if parent is not None else 0.0)
        table: dict[str, Any] = {
            "name": j.name,
            "parent": parent.name if parent is not None else "",
            "offset": [_round(float(v)) for v in pos],
            "kind": j.kind,
        }
        if j.kind in ("hinge", "prismatic"):
            table["axis"] = [_round(float(v)) for v in j.axis]
        if j.limits:
            table["limits"] = [list(lim) for lim in j.limits]
        out.append(table)
    return out


def _round(v: float) -> float:
    return 0.0 if abs(v) < 1e-9 else round(v, 9)


def character_rig(table: dict[str, Any], where: Where) -> tuple[Character, RigConfig]:
    """The character and its rig config, overrides applied (errors name the override)."""
    reject_unknown(table, RIG_KEYS, where)
    path = Path(table["file"])
    path = path if path.is_absolute() else where.base_dir / path
    character = load_character(path)
    tables = {t["name"]: t for t in joint_tables(character)}
    overrides = array_of_tables(table.get("joints", []), where.key("joints"), "rig.joints")
    for i, o in enumerate(overrides):
        w = where.key("joints").index(i)
        if not isinstance(o, dict):
            raise w.error("a table", o)
        reject_unknown(o, OVERRIDE_KEYS, w)
        name = o.get("name")
        if not isinstance(name, str) or name not in tables:
            raise w.key("name").error(
                f"a joint of {path.name}", name, suggest(str(name), tables) or "see puppet rig show"
            )
        merged = {**tables[str(name)], **o}
        if "kind" in o and "limits" not in o:
            merged.pop("limits", None)  # the file's limits were for the file's kind
        joint = parse(JointConfig, merged, w)  # report mistakes at the override's own key path
        file_limits = tables[str(name)].get("limits")
        if character.format == "urdf" and file_limits and "limits" in o:
            # a robot's limits are its hardware's: a config may narrow them, never widen
            for k, ((lo, hi), (flo, fhi)) in enumerate(
                zip(joint.limits, file_limits, strict=False)
            ):
                if lo < flo - 1e-9 or hi > fhi + 1e-9:
                    raise (
                        w.key("limits")
                        .index(k)
                        .error(f"limits inside the URDF's [{flo:g}, {fhi:g}]", [lo, hi])
                    )
        tables[str(name)] = merged
    rig_name = table.get("name", path.stem)
    if not isinstance(rig_name, str):
        raise where.key("name").error("a string", rig_name)
    rig = parse(
        RigConfig, {"name": rig_name, "joints": list(tables.values())}, Where(str(path), "rig")
    )
    return character, rig


#: VRM's spring factors are applied once per frame; they are read at this frame rate.
VRM_FRAME_HZ = 60.0
SPRING_MASS = 0.05  # kg per particle: any value, the VRM factors set accelerations
MOST_DRAG = 0.99  # a dragForce of 1 stops every motion at once: kept just below


#: VRM chains step four times per 60 Hz frame: as close to a viewer's motion as 1 kHz
#: and a quarter of the cost (each follow_parent step places its bones one by one)
VRM_SUBSTEP_HZ = 240.0


def spring_tables(character: Character, substep_hz: float = VRM_SUBSTEP_HZ) -> list[dict[str, Any]]:
    """The character's VRM springs as ``[[dynamics]]`` tables (SI units).

    VRM moves a bone's tail each frame by ``(1 − dragForce)`` of its last
    step, plus ``stiffness·dt`` toward the animated bone direction and
    ``gravityPower·dt`` along ``gravityDir``. Read at 60 frames a second as a
    force model on particles of mass m (bones of mean length L):

    * drag = m · 60 · −ln(1 − dragForce): velocity keeps (1 − dragForce) per 1/60 s;
    * stiffness = m · 60 · stiffness / L: the same pull for a small swing;
    * gravity_power = 60 · gravityPower (m/s²); radius = hitRadius.
    """
    by_name = {j.name: j for j in character.joints}
    out: list[dict[str, Any]] = []
    for spring in character.springs:
        pts = [by_name[n].position for n in spring.joints]
        mean = sum(float(np.linalg.norm(b - a)) for a, b in itertools.pairwise(pts))
        mean = max(mean / max(len(pts) - 1, 1), 1e-6)
        k = SPRING_MASS * VRM_FRAME_HZ * spring.stiffness / mean
        k = min(k, 0.9 * SPRING_MASS * substep_hz**2)  # the explicit spring's stability bound
        drag = -math.log(1.0 - min(spring.drag, MOST_DRAG)) * SPRING_MASS * VRM_FRAME_HZ
        g = tuple(float(v) for v in spring.gravity_dir)
        power = VRM_FRAME_HZ * spring.gravity if any(g) else 0.0
        table: dict[str, Any] = {
            "name": _chain_name(spring.name, out),
            "root": spring.joints[0],
            "tip": spring.joints[-1],
            "stiffness": k,
            "drag": drag,
            "mass": SPRING_MASS,
            "gravity_power": power,
            "gravity_dir": list(g) if any(g) else [0.0, -1.0, 0.0],
            "radius": spring.hit_radius,
            "substep_hz": substep_hz,
            "follow_parent": True,  # VRM turns each bone's rest direction with its parent
        }
        cols = [character.spring_colliders[c] for c in spring.colliders]
        if cols:
            table["colliders"] = [
                {"joint": c.joint, "radius": c.radius, "offset": list(c.offset)}
                | ({"shape": "capsule", "tail": list(c.tail)} if c.tail is not None else {})
                for c in cols
            ]
        out.append(table)
    return out


def _chain_name(name: str, taken: list[dict[str, Any]]) -> str:
    base = name.replace(".", "_") or "spring"
    names = {t["name"] for t in taken}
    out, k = base, 1
    while out in names:
        k += 1
        out = f"{base}_{k}"
    return out


def with_springs(
    data: dict[str, Any],
    character: Character,
    rig: dict[str, Any],
    where: Where,
    config: RigConfig | None = None,
) -> dict[str, Any]:
    """``data`` with the VRM's spring chains after the config's own ``[[dynamics]]``.

    A config chain wins: a VRM chain of the same name, or one that swings a
    joint a config chain swings, is left out; so is one whose joints the rig
    (``config``, overrides applied) no longer lets swing (made fixed, say).
    """
    on = rig.get("springs", True)
    if not isinstance(on, bool):
        raise where.key("springs").error("true or false", on)
    if not on or not character.springs:
        return data
    own = data.get("dynamics", [])
    own = [own] if isinstance(own, dict) else own
    if not isinstance(own, list) or not all(isinstance(t, dict) for t in own):
        return data  # the [[dynamics]] parser reports what is wrong with it
    parent = {j.name: character.joints[j.parent].name for j in character.joints if j.parent >= 0}
    names = {t.get("name") for t in own}
    swung: set[str] = set()
    for t in own:
        j = t.get("tip")
        while isinstance(j, str) and j in parent and j != t.get("root"):
            j = parent[j]
            swung.add(j)
    kinds = {j.name: j.kind for j in config.joints} if config is not None else {}
    kept = [
        t
        for t, s in zip(spring_tables(character), character.springs, strict=True)
        if t["name"] not in names
        and not swung & set(s.joints[:-1])
        and all(kinds.get(j, "ball") in ("ball", "hinge") for j in s.joints[:-1])
    ]
    return {**data, "dynamics": own + kept}


def look_at_ik(character: Character) -> dict[str, Any] | None:
    """The VRM lookAt as an ``[ik]`` look-at goal and constraints (TOML tables).

    The goal ``look`` starts a metre in front of the eyes (the head joint plus
    lookAt's offset); ``ik.look.x|y|z`` move it. A bone-type lookAt turns the
    eye joints, by the share of the angle its outer horizontal range map gives
    (output scale / input maximum), at most its output scale; otherwise, or
    without eye joints, the head turns towards the goal.
    """
    look = character.look_at
    if look is None:
        return None
    head = next(j for j in character.joints if j.name == look.head)
    eye = head.position + np.array(look.offset)
    goal = {
        "name": "look",
        "joint": look.head,
        "rest": [round(float(v), 4) for v in eye + np.array([0.0, 0.0, 1.0])],
    }
    eyes = [e for e in (look.left_eye, look.right_eye) if e]
    constraints: list[dict[str, Any]] = []
    if look.type == "bone" and eyes:
        outer = look.horizontal_outer
        share = min(max(outer.output_scale / max(outer.input_max, 1e-6), 0.0), 1.0)
        for e in eyes:
            constraints.append(
                {
                    "kind": "look_at",
                    "name": f"gaze_{e}",
                    "joint": e,
                    "goal": "look",
                    "max_angle_deg": round(outer.output_scale, 3),
                    "weight": round(share, 4),
                }
            )
    else:
        constraints.append(
            {
                "kind": "look_at",
                "name": "gaze",
                "joint": look.head,
                "goal": "look",
                "max_angle_deg": 60.0,
            }
        )
    return {"goals": [goal], "constraints": constraints}

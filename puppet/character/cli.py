"""``puppet rig show FILE``: a character file's joints, axes and rest pose, and TOML to paste."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from puppet.character import load_character
from puppet.character.model import Character
from puppet.character.rig import joint_tables, look_at_ik, spring_tables
from puppet.errors import ConfigError


def register(subparsers: Any) -> None:
    p = subparsers.add_parser("rig", help="inspect character files (glTF, GLB, VRM, URDF) as rigs")
    sub = p.add_subparsers(dest="rig_command", required=True)
    show = sub.add_parser("show", help="joints, axes, rest pose, blend shapes and override TOML")
    show.add_argument("file", type=Path)
    show.add_argument("--json", action="store_true", help="one JSON object instead of text")
    show.set_defaults(func=cmd_show)


def cmd_show(args: argparse.Namespace) -> int:
    try:
        character = load_character(args.file)
    except ConfigError as exc:
        print(f"puppet rig: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(summary(character), indent=1))
    else:
        print(text(character, args.file))
    return 0


def _bone_axis(character: Character, index: int) -> list[float]:
    """The file's bone direction at rest (towards its first child), rig frame."""
    j = character.joints[index]
    kids = [c for c in character.joints if c.parent == index]
    if kids:
        d = kids[0].position - j.position
    else:
        d = j.rest[:3, 1]  # a leaf: the joint's own y axis (Blender's bone axis)
    n = float(np.linalg.norm(d))
    return [round(float(v) / n, 3) for v in d] if n > 1e-9 else [0.0, 0.0, 0.0]


def summary(character: Character) -> dict[str, Any]:
    tables = joint_tables(character)
    for i, t in enumerate(tables):
        t["bone_axis"] = _bone_axis(character, i)
        t["dofs"] = _dofs(t)
    return {
        "file": str(character.path),
        "format": character.format,
        "joints": tables,
        "meshes": [
            {
                "name": m.name,
                "skinned": m.skinned,
                "triangles": sum(len(p.indices) for p in m.primitives),
            }
            for m in character.meshes
        ],
        "targets": sorted(character.binding_targets()),
        "humanoid": dict(character.humanoid),
        "look_at": None if character.look_at is None else character.look_at.type,
        "springs": [s.name for s in character.springs],
    }


def _dofs(table: dict[str, Any]) -> list[str]:
    name, kind = table["name"], table["kind"]
    if kind in ("hinge", "prismatic"):
        return [name]
    if kind == "fixed":
        return []
    rot = [f"{name}.{a}" for a in "zxy"]
    return ([f"{name}.t{a}" for a in "xyz"] + rot) if kind == "free" else rot


def text(character: Character, path: Path) -> str:
    s = summary(character)
    lines = [f"{path}: {character.format}, {len(character.joints)} joints"]
    lines.append(
        "  axes: the rig's (x = the character's left, y = up, z = forward) at the rest pose"
    )
    width = max(len(t["name"]) for t in s["joints"]) + 2 * max(
        _depth(character, i) for i in range(len(character.joints))
    )
    for i, t in enumerate(s["joints"]):
        label = "  " * _depth(character, i) + t["name"]
        pos = character.joints[i].position
        lines.append(
            f"  {label:<{width}}  {t['kind']:<9} at ({pos[0]:+.3f}, {pos[1]:+.3f}, {pos[2]:+.3f})"
            f"  bone {tuple(t['bone_axis'])}"
            + (f"  axis {tuple(round(a, 3) for a in t['axis'])}" if "axis" in t else "")
            + (
                f"  limits {[[round(v, 3) for v in lim] for lim in t['limits']]}"
                if t.get("limits")
                else ""
            )
        )
    for m in s["meshes"]:
        lines.append(
            f"  mesh {m['name']}: {m['triangles']} triangles, {'skinned' if m['skinned'] else 'rigid'}"
        )
    if s["targets"]:
        lines.append("  binding targets (0..1): " + ", ".join(s["targets"]))
    if s["humanoid"]:
        lines.append("  humanoid: " + ", ".join(f"{k}={v}" for k, v in s["humanoid"].items()))
    if s["look_at"]:
        lines.append(
            f"  lookAt: {s['look_at']} (relative to {character.look_at.head if character.look_at else ''})"
        )
    if s["springs"]:
        lines.append("  spring chains: " + ", ".join(s["springs"]))
    lines += ["", "# paste into your config and edit (axes in the rig frame, degrees):", "[rig]"]
    look = look_at_ik(character)
    lines.append(f'file = "{path}"')
    for t in s["joints"]:
        if t["kind"] in ("free", "fixed"):
            continue
        lines += ["", "# [[rig.joints]]", f'# name = "{t["name"]}"']
        lines.append('# kind = "hinge"   # ball (default) | hinge | prismatic | fixed')
        lines.append(f"# axis = {_axis_guess(t['bone_axis'])}")
        lines.append("# limits = [[-90, 90]]")
    springs = spring_tables(character)
    if springs:
        import tomlkit

        lines += ["", "# the VRM's spring bones, read as these [[dynamics]] chains by themselves"]
        lines.append(
            "# (a config chain of the same name replaces one; [rig] springs = false: none)"
        )
        text = tomlkit.dumps({"dynamics": [_rounded(t) for t in springs]})
        lines += [f"# {line}" if line else "#" for line in text.strip().splitlines()]
    if look is not None:
        lines += ["", "# the VRM lookAt as an IK look-at goal (bind ik.look.x|y|z):"]
        lines += _toml_tables("ik.goals", look["goals"]) + _toml_tables(
            "ik.constraints", look["constraints"]
        )
    return "\n".join(lines)


def _rounded(value: Any) -> Any:
    if isinstance(value, float):
        return round(value, 6)
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    return value


def _toml_tables(key: str, tables: list[dict[str, Any]]) -> list[str]:
    out = []
    for t in tables:
        out.append(f"[[{key}]]")
        out += [f"{k} = {json.dumps(v)}" for k, v in t.items()]
    return out


def _axis_guess(bone: list[float]) -> list[int]:
    """A hinge axis across the bone: x for vertical bones, z for horizontal ones."""
    return [1, 0, 0] if abs(bone[1]) >= max(abs(bone[0]), abs(bone[2])) else [0, 0, 1]


def _depth(character: Character, i: int) -> int:
    d = 0
    while character.joints[i].parent >= 0:
        i, d = character.joints[i].parent, d + 1
    return d

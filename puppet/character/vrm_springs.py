"""A VRM's spring bones: ``VRMC_springBone`` (1.0) or ``secondaryAnimation`` (0.x).

Read into :class:`Spring` chains and :class:`SpringCollider` shapes in the rig
frame, the file's own units kept (``puppet.character.rig`` turns them into
``[[dynamics]]`` chains). Data the chains cannot use is an error naming the
extension key, as for the rest of the file.

* 1.0: a spring lists its joints root first; each bone takes the settings of
  its upper joint (the last joint is the tail). Collider offsets are in the
  node's frame; colliders gather into groups that springs name.
* 0.x: a bone group names root bones; every bone below a root swings, one
  chain per branch, and each leaf gets a tail 7 cm further along its bone
  (as UniVRM does). Offsets and directions were written in Unity's frame:
  z is turned, and the figure, like the loader's, faces +Z.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from puppet.character.gltf import Document, unique_name
from puppet.character.model import Character, CharacterJoint, Spring, SpringCollider

EXT1 = "extensions.VRMC_springBone"
EXT0 = "extensions.VRM.secondaryAnimation"
LEAF_TAIL_M = 0.07  # UniVRM's tail past a leaf bone
#: VRM 1.0 defaults (the spec's, as three-vrm applies them)
DEFAULTS = {"stiffness": 1.0, "dragForce": 0.4, "gravityPower": 0.0, "hitRadius": 0.0}
Vec3 = tuple[float, float, float]


def _index(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _list(doc: Document, d: dict[str, Any], key: str, at: str) -> list[Any]:
    value = d.get(key, [])
    if not isinstance(value, list):
        raise doc.fail(f"{at}.{key}", "an array", value)
    return value


def _obj(doc: Document, value: Any, at: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise doc.fail(at, "an object", value)
    return value


def _num(
    doc: Document, d: dict[str, Any], key: str, at: str, default: float, hi: float = 1e6
) -> float:
    value = d.get(key, default)
    ok = _index(value) or isinstance(value, float)
    if not ok or not math.isfinite(value) or not 0.0 <= value <= hi:
        raise doc.fail(f"{at}.{key}", f"a number in [0, {hi:g}]", value)
    return float(value)


def _vec(doc: Document, value: Any, at: str, default: Vec3, xyz: bool) -> Vec3:
    """Three numbers: a list (1.0) or an ``{x, y, z}`` object (0.x)."""
    if value is None:
        return default
    if xyz and isinstance(value, dict):
        value = [value.get(k, 0.0) for k in "xyz"]
    ok = isinstance(value, list) and len(value) == 3
    if ok and all((_index(v) or isinstance(v, float)) and abs(v) <= 1e6 for v in value):
        return (float(value[0]), float(value[1]), float(value[2]))
    raise doc.fail(at, "{x, y, z} numbers" if xyz else "3 numbers", value)


def _joint_of(doc: Document, node: Any, by_node: dict[int, int], at: str) -> int:
    if not _index(node) or node not in by_node:
        raise doc.fail(at, "a node of the character's skeleton", node)
    return by_node[node]


def _in_rig(joint: CharacterJoint, v: Vec3) -> Vec3:
    """A vector in the node's frame → the joint's world-aligned frame (rig axes, metres)."""
    r = joint.rest[:3, :3] @ np.array(v)
    return (float(r[0]), float(r[1]), float(r[2]))


def _scale(joint: CharacterJoint) -> float:
    return float(np.linalg.norm(joint.rest[:3, 0]))


def _claim(doc: Document, used: dict[int, str], j: int, name: str, at: str) -> None:
    if j in used:
        raise doc.fail(at, "a joint that no other spring swings", f"also in {used[j]!r}")
    used[j] = name


def spring_nodes1(ext: Any) -> list[int]:
    """Nodes a 1.0 spring or collider uses (they must be joints even outside any skin)."""
    if not isinstance(ext, dict):
        return []
    nodes: list[Any] = []
    for s in ext.get("springs", []) if isinstance(ext.get("springs"), list) else []:
        joints = s.get("joints") if isinstance(s, dict) else None
        nodes += [j.get("node") for j in joints or [] if isinstance(j, dict)]
    for c in ext.get("colliders", []) if isinstance(ext.get("colliders"), list) else []:
        nodes.append(c.get("node") if isinstance(c, dict) else None)
    return [n for n in nodes if _index(n)]


def springs1(
    doc: Document, base: Character, ext: Any
) -> tuple[tuple[Spring, ...], tuple[SpringCollider, ...]]:
    if ext is None:
        return (), ()
    ext = _obj(doc, ext, EXT1)
    by_node = {j.node: i for i, j in enumerate(base.joints) if j.node >= 0}
    colliders: list[SpringCollider] = []
    for i, c in enumerate(_list(doc, ext, "colliders", EXT1)):
        at = f"{EXT1}.colliders[{i}]"
        c = _obj(doc, c, at)
        joint = base.joints[_joint_of(doc, c.get("node"), by_node, f"{at}.node")]
        shape = _obj(doc, c.get("shape"), f"{at}.shape")
        kind = next((k for k in ("sphere", "capsule") if k in shape), None)
        if kind is None:
            raise doc.fail(f"{at}.shape", "a sphere or a capsule", sorted(shape))
        s = _obj(doc, shape[kind], f"{at}.shape.{kind}")
        sat = f"{at}.shape.{kind}"
        offset = _in_rig(joint, _vec(doc, s.get("offset"), f"{sat}.offset", (0.0, 0.0, 0.0), False))
        tail = None
        if kind == "capsule":
            tail = _in_rig(joint, _vec(doc, s.get("tail"), f"{sat}.tail", (0.0, 0.0, 0.0), False))
        radius = _num(doc, s, "radius", sat, 0.0) * _scale(joint)
        colliders.append(SpringCollider(joint.name, radius, offset, tail))
    groups: list[tuple[int, ...]] = []
    for g_i, g in enumerate(_list(doc, ext, "colliderGroups", EXT1)):
        at = f"{EXT1}.colliderGroups[{g_i}]"
        members = _list(doc, _obj(doc, g, at), "colliders", at)
        for k, m in enumerate(members):
            if not _index(m) or not 0 <= m < len(colliders):
                raise doc.fail(f"{at}.colliders[{k}]", f"a collider index < {len(colliders)}", m)
        groups.append(tuple(members))
    springs: list[Spring] = []
    used: dict[int, str] = {}
    for i, s in enumerate(_list(doc, ext, "springs", EXT1)):
        at = f"{EXT1}.springs[{i}]"
        s = _obj(doc, s, at)
        name = s.get("name", f"spring{i}")
        name = name if isinstance(name, str) and name else f"spring{i}"
        joints = _list(doc, s, "joints", at)
        idx: list[int] = []
        settings: dict[str, list[float]] = {k: [] for k in DEFAULTS}
        dirs: list[Vec3] = []
        for k, j in enumerate(joints):
            jat = f"{at}.joints[{k}]"
            j = _obj(doc, j, jat)
            ji = _joint_of(doc, j.get("node"), by_node, f"{jat}.node")
            if idx and base.joints[ji].parent != idx[-1]:
                parent = base.joints[idx[-1]].name
                raise doc.fail(f"{jat}.node", f"a child of the joint before ({parent})", j["node"])
            for key, default in DEFAULTS.items():
                hi = 1.0 if key == "dragForce" else 1e6
                settings[key].append(_num(doc, j, key, jat, default, hi))
            dirs.append(
                _vec(doc, j.get("gravityDir"), f"{jat}.gravityDir", (0.0, -1.0, 0.0), False)
            )
            idx.append(ji)
        if len(idx) < 2:  # no bone: nothing swings (three-vrm makes no joint either)
            continue
        for k, ji in enumerate(idx[:-1]):
            _claim(doc, used, ji, name, f"{at}.joints[{k}].node")
        cg = _list(doc, s, "colliderGroups", at)
        hits: list[int] = []
        for k, g in enumerate(cg):
            if not _index(g) or not 0 <= g < len(groups):
                raise doc.fail(f"{at}.colliderGroups[{k}]", f"a group index < {len(groups)}", g)
            hits += [c for c in groups[g] if c not in hits]
        bones = len(idx) - 1  # each bone takes its upper joint's settings
        mean = {k: sum(v[:bones]) / bones for k, v in settings.items()}
        gdir = np.mean(np.array(dirs[:bones]), axis=0)
        springs.append(
            Spring(
                name,
                tuple(base.joints[ji].name for ji in idx),
                mean["stiffness"],
                mean["dragForce"],
                mean["gravityPower"],
                (float(gdir[0]), float(gdir[1]), float(gdir[2])),
                mean["hitRadius"],
                tuple(hits),
            )
        )
    return tuple(springs), tuple(colliders)


def _children(doc: Document) -> list[list[int]]:
    nodes = doc.json.get("nodes", [])
    out: list[list[int]] = []
    for n in nodes if isinstance(nodes, list) else []:
        kids = n.get("children", []) if isinstance(n, dict) else []
        out.append([c for c in kids if _index(c)] if isinstance(kids, list) else [])
    return out


def spring_nodes0(doc: Document, vrm: Any) -> list[int]:
    """Nodes of 0.x bone groups (their roots and every node below) and collider groups."""
    sec = vrm.get("secondaryAnimation") if isinstance(vrm, dict) else None
    if not isinstance(sec, dict):
        return []
    kids = _children(doc)
    out: list[int] = []
    groups = sec.get("boneGroups")
    for g in groups if isinstance(groups, list) else []:
        roots = g.get("bones") if isinstance(g, dict) else None
        todo = [r for r in roots if _index(r)] if isinstance(roots, list) else []
        while todo:
            n = todo.pop()
            if 0 <= n < len(kids) and n not in out:
                out.append(n)
                todo += kids[n]
    cgs = sec.get("colliderGroups")
    for c in cgs if isinstance(cgs, list) else []:
        node = c.get("node") if isinstance(c, dict) else None
        if isinstance(node, int) and not isinstance(node, bool):
            out.append(node)
    return out


def _unity(v: Vec3) -> Vec3:
    """A 0.x vector as glTF stores it: Unity's z is turned (x, y, −z)."""
    return (v[0], v[1], -v[2])


def springs0(
    doc: Document, base: Character, vrm: dict[str, Any]
) -> tuple[Character, tuple[Spring, ...], tuple[SpringCollider, ...]]:
    """The 0.x springs; the character comes back with a tail joint below each leaf bone."""
    sec = vrm.get("secondaryAnimation")
    if sec is None:
        return base, (), ()
    sec = _obj(doc, sec, EXT0)
    by_node = {j.node: i for i, j in enumerate(base.joints) if j.node >= 0}
    colliders: list[SpringCollider] = []
    groups: list[tuple[int, ...]] = []
    for g_i, g in enumerate(_list(doc, sec, "colliderGroups", EXT0)):
        at = f"{EXT0}.colliderGroups[{g_i}]"
        g = _obj(doc, g, at)
        joint = base.joints[_joint_of(doc, g.get("node"), by_node, f"{at}.node")]
        members: list[int] = []
        for k, c in enumerate(_list(doc, g, "colliders", at)):
            cat = f"{at}.colliders[{k}]"
            c = _obj(doc, c, cat)
            off = _vec(doc, c.get("offset"), f"{cat}.offset", (0.0, 0.0, 0.0), True)
            radius = _num(doc, c, "radius", cat, 0.0) * _scale(joint)
            members.append(len(colliders))
            colliders.append(SpringCollider(joint.name, radius, _in_rig(joint, _unity(off))))
        groups.append(tuple(members))
    joints = list(base.joints)
    names = {j.name for j in joints}
    children: dict[int, list[int]] = {}
    for i, j in enumerate(joints):
        children.setdefault(j.parent, []).append(i)
    springs: list[Spring] = []
    used: dict[int, str] = {}
    for i, g in enumerate(_list(doc, sec, "boneGroups", EXT0)):
        at = f"{EXT0}.boneGroups[{i}]"
        g = _obj(doc, g, at)
        group = g.get("comment", "")
        group = group if isinstance(group, str) and group else f"spring{i}"
        params = (
            _num(doc, g, "stiffiness", at, 1.0),  # sic: the 0.x schema's spelling
            _num(doc, g, "dragForce", at, 0.4, 1.0),
            _num(doc, g, "gravityPower", at, 0.0),
        )
        gdir = _vec(doc, g.get("gravityDir"), f"{at}.gravityDir", (0.0, -1.0, 0.0), True)
        gdir = (-gdir[0], gdir[1], gdir[2])  # Unity's frame, the figure turned to face +Z
        hit = _num(doc, g, "hitRadius", at, 0.02)
        hits: list[int] = []
        for k, cg in enumerate(_list(doc, g, "colliderGroups", at)):
            if not _index(cg) or not 0 <= cg < len(groups):
                raise doc.fail(f"{at}.colliderGroups[{k}]", f"a group index < {len(groups)}", cg)
            hits += [c for c in groups[cg] if c not in hits]
        starts = [
            _joint_of(doc, r, by_node, f"{at}.bones[{k}]")
            for k, r in enumerate(_list(doc, g, "bones", at))
        ]
        while starts:  # one chain per branch: the first child goes on, the others start chains
            path = [starts.pop(0)]
            while children.get(path[-1]):
                kids = children[path[-1]]
                starts += kids[1:]
                path.append(kids[0])
            for ji in path:
                _claim(doc, used, ji, group, f"{at}.bones")
            leaf = joints[path[-1]]
            up = leaf.position - joints[leaf.parent].position if leaf.parent >= 0 else np.zeros(3)
            n = float(np.linalg.norm(up))
            rest = leaf.rest.copy()
            rest[:3, 3] += up / n * LEAF_TAIL_M if n > 1e-9 else (0.0, -LEAF_TAIL_M, 0.0)
            tail = unique_name(f"{leaf.name}_tail", names)
            path.append(len(joints))
            joints.append(CharacterJoint(tail, path[-2], -1, rest, "fixed"))
            chain = tuple(joints[j].name for j in path)
            springs.append(Spring(f"{group}_{chain[0]}", chain, *params, gdir, hit, tuple(hits)))
    with_tails = dataclasses.replace(base, joints=tuple(joints))
    return with_tails, tuple(springs), tuple(colliders)

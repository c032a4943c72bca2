"""VRM avatars: glTF plus the ``VRMC_vrm`` (1.0) or ``VRM`` (0.x) extension.

Kept on the character: the humanoid bone map (human bone → joint name, for VMC
streaming and retargeting), expressions with their morph target binds, lookAt
and the spring bone chains (read in ``vrm_springs``). VRM 0.x models face −Z; they are turned to face
+Z like every other character. First-person settings are ignored.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

from puppet.character.gltf import Document, get_floats, load_gltf, read_document, rotation_y
from puppet.character.model import (
    Character,
    Expression,
    LookAt,
    MorphBind,
    RangeMap,
    target_name,
)
from puppet.character.vrm_springs import spring_nodes0, spring_nodes1, springs0, springs1

#: VRM 0.x preset names → VRM 1.0 expression names.
VRM0_PRESETS = {
    "a": "aa", "i": "ih", "u": "ou", "e": "ee", "o": "oh",
    "blink": "blink", "blink_l": "blinkLeft", "blink_r": "blinkRight",
    "joy": "happy", "angry": "angry", "sorrow": "sad", "fun": "relaxed",
    "surprised": "surprised", "neutral": "neutral",
    "lookup": "lookUp", "lookdown": "lookDown", "lookleft": "lookLeft", "lookright": "lookRight",
}  # fmt: skip
#: VRM 0.x thumb bones were renamed in 1.0 (one joint further down the hand).
VRM0_BONES = {
    f"{side}Thumb{old}": f"{side}Thumb{new}"
    for side in ("left", "right")
    for old, new in (("Proximal", "Metacarpal"), ("Intermediate", "Proximal"))
}
OVERRIDES = ("none", "block", "blend")
OVERRIDE_KEYS = ("overrideBlink", "overrideLookAt", "overrideMouth")


def is_vrm(doc: Document) -> bool:
    ext = doc.json.get("extensions")
    return isinstance(ext, dict) and ("VRMC_vrm" in ext or "VRM" in ext)


def load_vrm(path: Path, doc: Document | None = None) -> Character:
    doc = doc if doc is not None else read_document(path)
    ext = doc.json.get("extensions")
    ext = ext if isinstance(ext, dict) else {}
    if isinstance(ext.get("VRMC_vrm"), dict):
        vrm = ext["VRMC_vrm"]
        extra = _bone_nodes(vrm, 1) + spring_nodes1(ext.get("VRMC_springBone"))
        base = load_gltf(path, doc=doc, extra_joints=extra)
        return _vrm1(doc, base, vrm, ext.get("VRMC_springBone"))
    if isinstance(ext.get("VRM"), dict):
        vrm = ext["VRM"]
        extra = _bone_nodes(vrm, 0) + spring_nodes0(doc, vrm)
        base = load_gltf(path, rotation_y(180.0), doc=doc, extra_joints=extra)
        return _vrm0(doc, base, vrm)
    return load_gltf(path, doc=doc)


def _bone_nodes(vrm: dict[str, Any], version: int) -> list[int]:
    """The human bones' nodes (they are joints even where no skin lists them)."""
    humanoid = vrm.get("humanoid")
    bones = humanoid.get("humanBones") if isinstance(humanoid, dict) else None
    if version == 1 and isinstance(bones, dict):
        nodes = [b.get("node") for b in bones.values() if isinstance(b, dict)]
    elif version == 0 and isinstance(bones, list):
        nodes = [b.get("node") for b in bones if isinstance(b, dict)]
    else:
        nodes = []
    return [n for n in nodes if isinstance(n, int) and not isinstance(n, bool)]


def _node_joint(base: Character) -> dict[int, str]:
    return {j.node: j.name for j in base.joints if j.node >= 0}


def _humanoid(
    doc: Document, base: Character, bones: list[tuple[Any, Any]], at: str
) -> dict[str, str]:
    by_node = _node_joint(base)
    out: dict[str, str] = {}
    for k, (bone, node) in enumerate(bones):
        if not isinstance(bone, str) or isinstance(node, bool) or not isinstance(node, int):
            raise doc.fail(f"{at}[{k}]", "a human bone name and a node index", (bone, node))
        if node in by_node:
            out[VRM0_BONES.get(bone, bone)] = by_node[node]
        else:
            raise doc.fail(f"{at}.{bone}.node", "a node of the scene", node)
    return out


def _vrm1(doc: Document, base: Character, vrm: dict[str, Any], spring: Any) -> Character:
    at = "extensions.VRMC_vrm"
    humanoid = vrm.get("humanoid", {})
    human = humanoid.get("humanBones", {}) if isinstance(humanoid, dict) else {}
    if not isinstance(human, dict):
        raise doc.fail(f"{at}.humanoid.humanBones", "an object", human)
    bones = [(b, v.get("node") if isinstance(v, dict) else v) for b, v in human.items()]
    mapping = _humanoid(doc, base, bones, f"{at}.humanoid.humanBones")
    node_mesh = {m.node: i for i, m in enumerate(base.meshes)}
    expressions: list[Expression] = []
    table = vrm.get("expressions", {})
    table = table if isinstance(table, dict) else {}
    for group in ("preset", "custom"):
        entries = table.get(group, {})
        if not isinstance(entries, dict):
            raise doc.fail(f"{at}.expressions.{group}", "an object", entries)
        for name, e in entries.items():
            eat = f"{at}.expressions.{group}.{name}"
            if not isinstance(e, dict):
                raise doc.fail(eat, "an object", e)
            binds: list[MorphBind] = []
            for k, b in enumerate(_list(e.get("morphTargetBinds"))):
                bat = f"{eat}.morphTargetBinds[{k}]"
                node = b.get("node") if isinstance(b, dict) else None
                if not isinstance(node, int) or isinstance(node, bool) or node not in node_mesh:
                    raise doc.fail(
                        f"{bat}.node",
                        "a node with a mesh",
                        b.get("node") if isinstance(b, dict) else b,
                    )
                m = node_mesh[b["node"]]
                binds.append(_bind(doc, base, m, b.get("index"), b.get("weight", 1.0), bat, 1.0))
            ob, ol, om = (str(e.get(k, "none")) for k in OVERRIDE_KEYS)
            for key, value in zip(OVERRIDE_KEYS, (ob, ol, om), strict=True):
                if value not in OVERRIDES:
                    raise doc.fail(f"{eat}.{key}", "none, block or blend", value)
            binary = e.get("isBinary") is True
            expressions.append(
                Expression(target_name(name), tuple(binds), binary, ob, ol, om, group == "preset")
            )
    look_at = _look_at1(doc, vrm.get("lookAt"), mapping, f"{at}.lookAt")
    springs, colliders = springs1(doc, base, spring)
    return dataclasses.replace(
        base,
        format="vrm1",
        humanoid=mapping,
        expressions=tuple(expressions),
        look_at=look_at,
        springs=springs,
        spring_colliders=colliders,
    )


def _bind(
    doc: Document, base: Character, mesh: int, index: Any, weight: Any, at: str, scale: float
) -> MorphBind:
    n = len(base.meshes[mesh].target_names)
    if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < n:
        raise doc.fail(f"{at}.index", f"a morph target index < {n}", index)
    if isinstance(weight, bool) or not isinstance(weight, int | float):
        raise doc.fail(f"{at}.weight", "a number", weight)
    return MorphBind(mesh, index, min(max(float(weight) / scale, 0.0), 1.0))


def _range1(doc: Document, value: Any, at: str) -> RangeMap:
    if value is None:
        return RangeMap()
    if not isinstance(value, dict):
        raise doc.fail(at, "an object", value)
    pair = get_floats(
        {"v": [value.get("inputMaxValue", 90.0), value.get("outputScale", 10.0)]},
        "v",
        2,
        at,
        doc,
        (),
    )
    return RangeMap(float(pair[0]), float(pair[1]))


def _look_at1(doc: Document, value: Any, mapping: dict[str, str], at: str) -> LookAt | None:
    if not isinstance(value, dict) or "head" not in mapping:
        return None
    offset = get_floats(value, "offsetFromHeadBone", 3, at, doc, (0.0, 0.06, 0.0))
    kind = value.get("type", "bone")
    if kind not in ("bone", "expression"):
        raise doc.fail(f"{at}.type", "bone or expression", kind)
    return LookAt(
        kind,
        mapping["head"],
        (float(offset[0]), float(offset[1]), float(offset[2])),
        _range1(doc, value.get("rangeMapHorizontalInner"), f"{at}.rangeMapHorizontalInner"),
        _range1(doc, value.get("rangeMapHorizontalOuter"), f"{at}.rangeMapHorizontalOuter"),
        _range1(doc, value.get("rangeMapVerticalDown"), f"{at}.rangeMapVerticalDown"),
        _range1(doc, value.get("rangeMapVerticalUp"), f"{at}.rangeMapVerticalUp"),
        left_eye=mapping.get("leftEye", ""),
        right_eye=mapping.get("rightEye", ""),
    )


def _number(value: Any, default: float) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        return default
    return float(value)


def _list(value: Any) -> list[Any]:
    return value if isinstance(value, list) else []


def _vrm0(doc: Document, base: Character, vrm: dict[str, Any]) -> Character:
    at = "extensions.VRM"
    humanoid = vrm.get("humanoid", {})
    bones_json = humanoid.get("humanBones", []) if isinstance(humanoid, dict) else []
    if not isinstance(bones_json, list):
        raise doc.fail(f"{at}.humanoid.humanBones", "an array", bones_json)
    bones = [
        (b.get("bone"), b.get("node")) if isinstance(b, dict) else (None, None) for b in bones_json
    ]
    mapping = _humanoid(doc, base, bones, f"{at}.humanoid.humanBones")
    expressions: list[Expression] = []
    master = vrm.get("blendShapeMaster", {})
    groups = master.get("blendShapeGroups", []) if isinstance(master, dict) else []
    for k, g in enumerate(groups if isinstance(groups, list) else []):
        gat = f"{at}.blendShapeMaster.blendShapeGroups[{k}]"
        if not isinstance(g, dict):
            raise doc.fail(gat, "an object", g)
        preset = str(g.get("presetName", "unknown")).lower()
        name = VRM0_PRESETS.get(preset) or target_name(str(g.get("name", f"group{k}")))
        binds: list[MorphBind] = []
        for b_i, b in enumerate(_list(g.get("binds"))):
            bat = f"{gat}.binds[{b_i}]"
            if not isinstance(b, dict):
                raise doc.fail(bat, "an object", b)
            meshes = [i for i, m in enumerate(base.meshes) if m.mesh == b.get("mesh")]
            if not meshes:
                raise doc.fail(f"{bat}.mesh", "a mesh placed in the scene", b.get("mesh"))
            binds.extend(
                _bind(doc, base, m, b.get("index"), b.get("weight", 100.0), bat, 100.0)
                for m in meshes
            )
        # 0.x has no overrides; 1.0 importers block blink and mouth for the emotions
        expressions.append(
            Expression(name, tuple(binds), g.get("isBinary") is True, preset=preset in VRM0_PRESETS)
        )
    first = vrm.get("firstPerson", {})
    look_at = None
    if isinstance(first, dict) and "head" in mapping:
        raw = first.get("firstPersonBoneOffset", {})  # 0.x: an {x, y, z} object
        xyz = [raw.get(k, 0.0) for k in "xyz"] if isinstance(raw, dict) else raw
        offset = get_floats({"o": xyz}, "o", 3, f"{at}.firstPerson.firstPersonBoneOffset", doc, ())
        kind = "expression" if str(first.get("lookAtTypeName", "Bone")) == "BlendShape" else "bone"

        def range0(key: str) -> RangeMap:
            v = first.get(key)
            if not isinstance(v, dict):
                return RangeMap()
            return RangeMap(_number(v.get("xRange"), 90.0), _number(v.get("yRange"), 10.0))

        look_at = LookAt(
            kind,
            mapping["head"],
            (-float(offset[0]), float(offset[1]), -float(offset[2])),  # turned to face +Z
            range0("lookAtHorizontalInner"),
            range0("lookAtHorizontalOuter"),
            range0("lookAtVerticalDown"),
            range0("lookAtVerticalUp"),
            mapping.get("leftEye", ""),
            mapping.get("rightEye", ""),
        )
    base, springs, colliders = springs0(doc, base, vrm)
    return dataclasses.replace(
        base,
        format="vrm0",
        humanoid=mapping,
        expressions=tuple(expressions),
        look_at=look_at,
        springs=springs,
        spring_colliders=colliders,
    )

"""Damaged glTF/GLB/VRM and URDF files: only the project's own one-line error, never a crash."""

from __future__ import annotations

import copy
import json
import struct
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

from fuzz_budget import cases
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from puppet.character.gltf import glb_bytes, load_gltf, parse_document
from puppet.character.model import CharacterError
from puppet.character.synth import synthetic_glb
from puppet.character.urdf import parse_urdf
from puppet.character.vrm import load_vrm

GLB = synthetic_glb(6, 120, morph_targets=1, seed=5)
_N = struct.unpack_from("<I", GLB, 12)[0]
DOC: dict[str, Any] = json.loads(GLB[20 : 20 + _N])
BIN = GLB[28 + _N :]
DOC["extensions"] = {
    "VRMC_vrm": {
        "specVersion": "1.0",
        "humanoid": {"humanBones": {"hips": {"node": 0}, "head": {"node": 3}}},
        "expressions": {
            "preset": {"aa": {"morphTargetBinds": [{"node": 6, "index": 0, "weight": 1.0}]}}
        },
        "lookAt": {"type": "bone", "offsetFromHeadBone": [0, 0.05, 0]},
    },
    "VRMC_springBone": {
        "springs": [
            {
                "name": "tail",
                "joints": [{"node": 4, "stiffness": 1.0}, {"node": 5}],
                "colliderGroups": [0],
            }
        ],
        "colliders": [
            {"node": 3, "shape": {"sphere": {"offset": [0, 0.1, 0], "radius": 0.1}}},
            {
                "node": 2,
                "shape": {"capsule": {"offset": [0, 0, 0], "tail": [0, 0.2, 0], "radius": 0.05}},
            },
        ],
        "colliderGroups": [{"colliders": [0, 1]}],
    },
}
VRM0 = {
    "humanoid": {"humanBones": [{"bone": "hips", "node": 0}, {"bone": "head", "node": 3}]},
    "blendShapeMaster": {
        "blendShapeGroups": [{"presetName": "a", "binds": [{"mesh": 0, "index": 0, "weight": 100}]}]
    },
    "firstPerson": {
        "firstPersonBoneOffset": {"x": 0, "y": 0.06, "z": 0},
        "lookAtHorizontalInner": {"xRange": 90},
    },
    "secondaryAnimation": {
        "boneGroups": [
            {
                "bones": [4],
                "stiffiness": 1,
                "gravityDir": {"x": 0, "y": -1, "z": 0},
                "colliderGroups": [0],
            }
        ],
        "colliderGroups": [
            {"node": 3, "colliders": [{"offset": {"x": 0, "y": 0.1, "z": 0}, "radius": 0.1}]}
        ],
    },
}
URDF = (Path(__file__).resolve().parent.parent / "data" / "characters" / "nodder.urdf").read_text()
FUZZ = settings(
    max_examples=cases(150), deadline=1000, suppress_health_check=[HealthCheck.too_slow]
)


DOC0 = {**DOC, "extensions": {"VRM": VRM0}}


def _read(data: bytes, suffix: str = ".vrm") -> None:
    path = Path(f"/nonexistent/fuzz{suffix}")
    try:
        doc = parse_document(path, data)
        load_vrm(path, doc)
        load_gltf(path, doc=doc)
    except CharacterError as exc:
        assert "\n" not in str(exc)


@FUZZ
@given(st.data())
def test_damaged_glb_bytes(data: st.DataObject) -> None:
    raw = bytearray(glb_bytes(DOC, BIN))
    for _ in range(data.draw(st.integers(1, 8))):
        at = data.draw(st.integers(0, len(raw) - 1))
        raw[at] = data.draw(st.integers(0, 255))
    cut = data.draw(st.one_of(st.none(), st.integers(0, len(raw))))
    _read(bytes(raw[:cut]))


_VALUES = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-3, 40)
    | st.floats(allow_nan=True)
    | st.text(max_size=4),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=3)
    ),
    max_leaves=8,
)


def _paths(obj: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(obj, dict):
        for k, v in obj.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(obj, list) and len(obj) <= 16:
        for i, v in enumerate(obj):
            out += _paths(v, (*prefix, i))
    return out


PATHS = [p for p in _paths(DOC) if p]
PATHS0 = [p for p in _paths(DOC0) if p and p[0] == "extensions"]


@FUZZ
@given(
    st.booleans(),
    st.lists(st.tuples(st.sampled_from(PATHS + PATHS0), _VALUES), min_size=1, max_size=4),
)
@example(
    False,
    [
        (
            (
                "extensions",
                "VRMC_vrm",
                "expressions",
                "preset",
                "aa",
                "morphTargetBinds",
                0,
                "node",
            ),
            [],
        )
    ],
)
@example(False, [(("nodes", 1, "scale"), [1e300, 1e300, 1e300])])
def test_damaged_gltf_json(vrm0: bool, edits: list[tuple[tuple[Any, ...], Any]]) -> None:
    doc = copy.deepcopy(DOC0 if vrm0 else DOC)
    for path, value in edits:
        at: Any = doc
        try:
            for key in path[:-1]:
                at = at[key]
            at[path[-1]] = value
        except (KeyError, IndexError, TypeError):
            continue
    _read(glb_bytes(doc, BIN))


@FUZZ
@given(st.data())
def test_damaged_urdf(data: st.DataObject) -> None:
    root = ET.fromstring(URDF)
    elements = list(root.iter())
    for _ in range(data.draw(st.integers(1, 5))):
        el = data.draw(st.sampled_from(elements))
        action = data.draw(st.sampled_from(["attr", "drop", "tag"]))
        if action == "attr" and el.attrib:
            key = data.draw(st.sampled_from(sorted(el.attrib)))
            el.set(key, data.draw(st.text(alphabet="0123456789 .-abe", max_size=12)))
        elif action == "drop" and len(el):
            el.remove(data.draw(st.sampled_from(list(el))))
        else:
            el.tag = data.draw(
                st.sampled_from(["link", "joint", "visual", "geometry", "box", "robot", "x"])
            )
    try:
        parse_urdf(Path("/nonexistent/fuzz.urdf"), root)
    except CharacterError as exc:
        assert "\n" not in str(exc)

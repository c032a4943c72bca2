"""glTF 2.0 (``.gltf``, ``.glb``) → :class:`Character`; VRM files add their extension on top.

The reader validates every element it uses (types, index ranges, accessor
bounds, matrices) against the JSON itself and names the element in its error:
pygltflib's dataclasses accept any JSON without checking it, so it is used
where it earns its place, writing files (see :mod:`puppet.character.export`).

What becomes a joint: for a skinned file, the joints of every skin used in the
scene (one tree; several top-level joints get their closest common ancestor as
the root); for an unskinned file, every node of the scene (a rigid hierarchy).
"""

from __future__ import annotations

import base64
import json
import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from puppet.anim import quat
from puppet.character.model import (
    Character,
    CharacterJoint,
    Image,
    Material,
    MeshInstance,
    Primitive,
    bad,
    target_name,
)

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
#: Required extensions this reader can honour (the rest are refused by name).
SUPPORTED_REQUIRED = frozenset({"KHR_mesh_quantization", "KHR_materials_unlit"})
COMPONENTS: dict[int, np.dtype[Any]] = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
MAX_ELEMENTS = 1 << 26  # an accessor larger than this is not a character


@dataclass
class Document:
    """The parsed JSON with its buffers, and helpers that check as they read."""

    file: Path
    json: dict[str, Any]
    buffers: list[bytes]
    binary: bytes

    def fail(self, element: str, expected: str, found: object = None) -> Exception:
        return bad(self.file, element, expected, found)

    def array(self, key: str) -> list[Any]:
        value = self.json.get(key, [])
        if not isinstance(value, list):
            raise self.fail(key, "an array", type(value).__name__)
        return value

    def item(self, key: str, index: Any, element: str) -> dict[str, Any]:
        items = self.array(key)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(items):
            raise self.fail(element, f"an index into {key} (0..{len(items) - 1})", index)
        value = items[index]
        if not isinstance(value, dict):
            raise self.fail(f"{key}[{index}]", "an object", type(value).__name__)
        return value


def get_int(
    d: dict[str, Any], key: str, element: str, doc: Document, default: int | None = None
) -> int:
    value = d.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise doc.fail(f"{element}.{key}", "an integer", value)
    return value


def get_floats(
    d: dict[str, Any], key: str, n: int, element: str, doc: Document, default: Sequence[float]
) -> np.ndarray:
    value = d.get(key, default)
    ok = isinstance(value, list | tuple) and len(value) == n
    if ok and all(isinstance(v, int | float) and not isinstance(v, bool) for v in value):
        arr = np.array(value, dtype=float)
        if np.all(np.isfinite(arr)):
            return arr
    raise doc.fail(f"{element}.{key}", f"{n} finite numbers", value)


# --- container ------------------------------------------------------------------


def read_document(path: Path) -> Document:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise bad(path, "", "a readable file", exc.strerror or str(exc)) from None
    return parse_document(path, data)


def parse_document(path: Path, data: bytes) -> Document:
    """A .gltf (JSON) or .glb (binary container) file's bytes → :class:`Document`."""
    binary = b""
    if data[:4] == b"glTF":
        text, binary = _glb_chunks(path, data)
    elif path.suffix.lower() in (".glb", ".vrm"):
        raise bad(path, "byte 0", "the GLB magic 'glTF'", data[:4])
    else:
        text = data
    try:
        doc_json = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise bad(path, "JSON", "valid glTF JSON", str(exc)) from None
    if not isinstance(doc_json, dict):
        raise bad(path, "JSON", "a glTF object", type(doc_json).__name__)
    doc = Document(path, doc_json, [], binary)
    asset = doc_json.get("asset")
    version = asset.get("version") if isinstance(asset, dict) else None
    if not isinstance(version, str) or not version.startswith("2."):
        raise doc.fail("asset.version", "glTF version '2.x'", version)
    required = doc_json.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise doc.fail("extensionsRequired", "an array of names", required)
    for i, name in enumerate(required):
        if name not in SUPPORTED_REQUIRED:
            hint = " (re-export without mesh compression)" if "compression" in str(name) else ""
            raise doc.fail(
                f"extensionsRequired[{i}]",
                f"an extension this reader supports ({', '.join(sorted(SUPPORTED_REQUIRED))}){hint}",
                name,
            )
    doc.buffers = [_buffer(doc, i, b) for i, b in enumerate(doc.array("buffers"))]
    return doc


def _glb_chunks(path: Path, data: bytes) -> tuple[bytes, bytes]:
    if len(data) < 20:
        raise bad(path, "GLB header", "at least 20 bytes", f"{len(data)} bytes")
    _, version, length = struct.unpack_from("<III", data, 0)
    if version != 2:
        raise bad(path, "GLB header byte 4", "container version 2", version)
    if length != len(data):
        raise bad(path, "GLB header byte 8", f"the file length {len(data)}", length)
    chunks: list[tuple[int, bytes]] = []
    at = 12
    while at < len(data):
        if at + 8 > len(data):
            raise bad(path, f"GLB byte {at}", "a chunk header (8 bytes)", f"{len(data) - at} bytes")
        size, kind = struct.unpack_from("<II", data, at)
        if at + 8 + size > len(data):
            raise bad(path, f"GLB chunk at byte {at}", f"≤ {len(data) - at - 8} bytes", size)
        chunks.append((kind, data[at + 8 : at + 8 + size]))
        at += 8 + size
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise bad(path, "GLB byte 12", "a JSON chunk first", chunks[0][0] if chunks else "none")
    binary = next((c for k, c in chunks[1:] if k == CHUNK_BIN), b"")
    return chunks[0][1], binary


def _buffer(doc: Document, i: int, b: Any) -> bytes:
    element = f"buffers[{i}]"
    if not isinstance(b, dict):
        raise doc.fail(element, "an object", type(b).__name__)
    length = get_int(b, "byteLength", element, doc)
    uri = b.get("uri")
    if uri is None:
        if i != 0:
            raise doc.fail(f"{element}.uri", "a uri (only buffer 0 may be the GLB chunk)")
        data = doc.binary
    elif not isinstance(uri, str):
        raise doc.fail(f"{element}.uri", "a string", uri)
    else:
        data = _uri_bytes(doc, uri, f"{element}.uri")
    if len(data) < length:
        raise doc.fail(f"{element}.byteLength", f"≤ {len(data)} (the bytes present)", length)
    return data[:length]


def _uri_bytes(doc: Document, uri: str, element: str) -> bytes:
    if uri.startswith("data:"):
        head, _, payload = uri.partition(",")
        if not head.endswith(";base64"):
            raise doc.fail(element, "a base64 data URI", head)
        try:
            return base64.b64decode(payload, validate=True)
        except ValueError:
            raise doc.fail(element, "valid base64 data") from None
    from urllib.parse import unquote

    target = doc.file.parent / unquote(uri)
    try:
        return target.read_bytes()
    except OSError as exc:
        raise doc.fail(
            element, "a readable file beside the glTF", f"{uri} ({exc.strerror})"
        ) from None


def glb_bytes(doc: dict[str, Any], blob: bytes) -> bytes:
    """A glTF JSON document and its binary chunk as a GLB container."""

    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    blob = blob + b"\0" * (-len(blob) % 4)
    chunks = struct.pack("<II", len(text), 0x4E4F534A) + text
    if blob:
        chunks += struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks


# --- accessors ------------------------------------------------------------------


def accessor(doc: Document, index: Any, element: str, normalise: bool = True) -> np.ndarray:
    """An accessor's elements as a (count, width) array (float for normalised ints)."""
    acc = doc.item("accessors", index, element)
    at = f"accessors[{index}]"
    ctype = get_int(acc, "componentType", at, doc)
    if ctype not in COMPONENTS:
        raise doc.fail(f"{at}.componentType", "one of 5120…5126 (not 5124)", ctype)
    kind = acc.get("type")
    if not isinstance(kind, str) or kind not in WIDTH:
        raise doc.fail(f"{at}.type", "SCALAR, VEC2…4 or MAT2…4", kind)
    count = get_int(acc, "count", at, doc)
    if not 0 <= count <= MAX_ELEMENTS:
        raise doc.fail(f"{at}.count", f"0..{MAX_ELEMENTS}", count)
    dtype, width = COMPONENTS[ctype], WIDTH[kind]
    if kind in ("MAT2", "MAT3") and dtype.itemsize < 4:
        raise doc.fail(
            f"{at}.type", "a float or 32-bit matrix (padded byte matrices unsupported)", kind
        )
    if "bufferView" in acc:
        out = _view_elements(doc, acc, at, dtype, width, count)
    else:
        out = np.zeros((count, width), dtype=dtype)
    if "sparse" in acc:
        out = _sparse(doc, acc["sparse"], f"{at}.sparse", out, dtype, width)
    normalized = acc.get("normalized", False) is True
    if normalise and normalized and dtype.kind in "iu":
        scale = float(np.iinfo(dtype).max)
        return np.maximum(out.astype(np.float32) / scale, -1.0)
    return out


def _view_elements(
    doc: Document, acc: dict[str, Any], at: str, dtype: np.dtype[Any], width: int, count: int
) -> np.ndarray:
    view_index = acc.get("bufferView")
    view = doc.item("bufferViews", view_index, f"{at}.bufferView")
    vat = f"bufferViews[{view_index}]"
    buffer = get_int(view, "buffer", vat, doc)
    if not 0 <= buffer < len(doc.buffers):
        raise doc.fail(
            f"{vat}.buffer", f"an index into buffers (0..{len(doc.buffers) - 1})", buffer
        )
    data = doc.buffers[buffer]
    v_off = get_int(view, "byteOffset", vat, doc, 0)
    v_len = get_int(view, "byteLength", vat, doc)
    if v_off < 0 or v_len < 0 or v_off + v_len > len(data):
        raise doc.fail(
            vat, f"a range inside buffer {buffer} ({len(data)} bytes)", f"{v_off}+{v_len}"
        )
    a_off = get_int(acc, "byteOffset", at, doc, 0)
    element = dtype.itemsize * width
    stride = get_int(view, "byteStride", vat, doc, element) or element
    if a_off < 0 or stride < element:
        raise doc.fail(f"{at}.byteOffset", "a non-negative offset and stride ≥ element size", a_off)
    if count == 0:
        return np.zeros((0, width), dtype=dtype)
    end = a_off + stride * (count - 1) + element
    if end > v_len:
        raise doc.fail(
            at, f"elements inside bufferView {view_index} ({v_len} bytes)", f"{end} bytes"
        )
    raw = np.frombuffer(data, np.uint8, count=v_len - a_off, offset=v_off + a_off)
    if stride == element:
        return raw[: count * element].view(dtype).reshape(count, width).copy()
    rows = np.lib.stride_tricks.as_strided(raw, (count, element), (stride, 1))
    return np.ascontiguousarray(rows).view(dtype).reshape(count, width)


def _sparse(
    doc: Document, sparse: Any, at: str, out: np.ndarray, dtype: np.dtype[Any], width: int
) -> np.ndarray:
    if not isinstance(sparse, dict) or not isinstance(sparse.get("indices"), dict):
        raise doc.fail(at, "an object with count, indices and values", sparse)
    count = get_int(sparse, "count", at, doc)
    values = sparse.get("values")
    if not isinstance(values, dict) or not 0 < count <= len(out):
        raise doc.fail(at, f"1..{len(out)} values", count)
    idx_acc = {"type": "SCALAR", "count": count, **sparse["indices"]}
    val_acc = {"type": "SCALAR", "count": count * width, "componentType": 0, **values}
    val_acc["componentType"] = next(k for k, v in COMPONENTS.items() if v == dtype)
    ictype = get_int(idx_acc, "componentType", f"{at}.indices", doc)
    if ictype not in (5121, 5123, 5125):
        raise doc.fail(f"{at}.indices.componentType", "5121, 5123 or 5125", ictype)
    idx = _view_elements(doc, idx_acc, f"{at}.indices", COMPONENTS[ictype], 1, count)[:, 0]
    vals = _view_elements(doc, val_acc, f"{at}.values", dtype, width, count)
    if len(idx) and int(idx.max()) >= len(out):
        raise doc.fail(f"{at}.indices", f"indices < {len(out)}", int(idx.max()))
    out = out.copy()
    out[idx.astype(np.intp)] = vals
    return out


# --- nodes ----------------------------------------------------------------------


def quat_matrix(q: np.ndarray) -> np.ndarray:
    """Unit quaternion in glTF's order (x, y, z, w) → 3×3 rotation."""
    return quat.to_matrix(np.array([q[3], q[0], q[1], q[2]]))


def node_matrix(doc: Document, i: int, node: dict[str, Any]) -> np.ndarray:
    """A node's local 4×4 from ``matrix`` or TRS (quaternions renormalised)."""
    at = f"nodes[{i}]"
    if "matrix" in node:
        m = get_floats(node, "matrix", 16, at, doc, ()).reshape(4, 4).T  # column-major
        if not np.allclose(m[3], (0, 0, 0, 1)) or abs(np.linalg.det(m[:3, :3])) < 1e-12:
            raise doc.fail(f"{at}.matrix", "an invertible affine matrix", m.T.ravel().tolist())
        return m
    t = get_floats(node, "translation", 3, at, doc, (0.0, 0.0, 0.0))
    q = get_floats(node, "rotation", 4, at, doc, (0.0, 0.0, 0.0, 1.0))
    s = get_floats(node, "scale", 3, at, doc, (1.0, 1.0, 1.0))
    norm = float(np.linalg.norm(q))
    if not 1e-6 < norm < 1e6:
        raise doc.fail(f"{at}.rotation", "a unit quaternion", q.tolist())
    m = np.eye(4)
    m[:3, :3] = quat_matrix(q / norm) * s
    m[:3, 3] = t
    return m


def node_parents(doc: Document) -> list[int]:
    """Each node's parent (-1 for none); refuses shared children and cycles."""
    nodes = doc.array("nodes")
    parent = [-1] * len(nodes)
    for i in range(len(nodes)):
        node = doc.item("nodes", i, f"nodes[{i}]")
        children = node.get("children", [])
        if not isinstance(children, list):
            raise doc.fail(f"nodes[{i}].children", "an array of node indices", children)
        for k, c in enumerate(children):
            doc.item("nodes", c, f"nodes[{i}].children[{k}]")
            if parent[c] != -1 or c == i:
                raise doc.fail(
                    f"nodes[{i}].children[{k}]",
                    "a node with one parent (a tree)",
                    f"node {c} again",
                )
            parent[c] = i
    for i in range(len(nodes)):
        seen, at = 0, i
        while at >= 0:
            at, seen = parent[at], seen + 1
            if seen > len(nodes):
                raise doc.fail(f"nodes[{i}]", "a node tree without cycles", "a cycle")
    return parent


def scene_nodes(doc: Document, parents: list[int]) -> list[int]:
    """Nodes of the default scene (or scene 0), parents first."""
    scenes = doc.array("scenes")
    if not scenes:
        roots = [i for i, p in enumerate(parents) if p < 0]
    else:
        index = doc.json.get("scene", 0)
        scene = doc.item("scenes", index, "scene")
        roots = scene.get("nodes", [])
        if not isinstance(roots, list):
            raise doc.fail(f"scenes[{index}].nodes", "an array of node indices", roots)
        for k, r in enumerate(roots):
            doc.item("nodes", r, f"scenes[{index}].nodes[{k}]")
            if parents[r] >= 0:
                raise doc.fail(
                    f"scenes[{index}].nodes[{k}]", "a root node", f"node {r} has a parent"
                )
    order: list[int] = []
    stack = list(reversed(roots))
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(reversed(doc.item("nodes", n, f"nodes[{n}]").get("children", [])))
    return order


# --- the character ---------------------------------------------------------------


def load_gltf(
    path: Path,
    conversion: np.ndarray | None = None,
    doc: Document | None = None,
    extra_joints: Sequence[int] = (),
) -> Character:
    """Read a glTF/GLB file as a character (``conversion``: file frame → rig frame).

    ``extra_joints``: nodes that must be joints although no skin lists them (a
    VRM's human bones); they join the skin's tree where they hang from it.
    """
    doc = doc if doc is not None else read_document(path)
    conv = np.eye(4) if conversion is None else conversion
    parents = node_parents(doc)
    order = scene_nodes(doc, parents)
    if not order:
        raise doc.fail("scenes", "a scene with nodes", "none")
    in_scene = set(order)
    local = {n: node_matrix(doc, n, doc.item("nodes", n, f"nodes[{n}]")) for n in order}
    world: dict[int, np.ndarray] = {}
    for n in order:
        p = parents[n]
        world[n] = local[n] if p < 0 else world[p] @ local[n]
    world = {n: conv @ m for n, m in world.items()}

    skin_of = {}
    for n in order:
        node = doc.json["nodes"][n]
        if "mesh" in node and "skin" in node:
            skin_of[n] = get_int(node, "skin", f"nodes[{n}]", doc)
    joint_nodes = _joint_nodes(doc, skin_of, order, parents, in_scene, extra_joints)
    joints, node_joint = _joints(doc, joint_nodes, parents, world)

    materials, images = _materials(doc)
    meshes: list[MeshInstance] = []
    for n in order:
        node = doc.json["nodes"][n]
        if "mesh" not in node:
            continue
        mesh_index = node["mesh"]
        mesh = doc.item("meshes", mesh_index, f"nodes[{n}].mesh")
        if n in skin_of:
            slots, bind = _skin_binds(doc, skin_of[n], node_joint, joints)
        else:
            carrier = n
            while carrier >= 0 and carrier not in node_joint:
                carrier = parents[carrier]
            j = node_joint.get(carrier, 0)
            slots = np.array([j], dtype=np.intp)
            bind = (_to_joint(joints[j]) @ world[n])[None]
        raw_name = mesh.get("name")
        name = raw_name if isinstance(raw_name, str) else f"mesh{mesh_index}"
        meshes.append(
            _mesh_instance(
                doc,
                n,
                mesh_index,
                mesh,
                target_name(name),
                slots,
                bind,
                len(materials),
                n in skin_of,
            )
        )
    _unique_mesh_names(meshes)
    return Character(
        path=path,
        format="gltf",
        joints=tuple(joints),
        meshes=tuple(meshes),
        materials=tuple(materials),
        images=tuple(images),
        conversion=conv,
        document=doc.json,
        buffers=tuple(doc.buffers),
    )


def _joint_nodes(
    doc: Document,
    skin_of: dict[int, int],
    order: list[int],
    parents: list[int],
    in_scene: set[int],
    extra: Sequence[int] = (),
) -> list[int]:
    """The nodes that become joints, parents first."""
    if not skin_of:
        return order
    wanted: set[int] = {n for n in extra if n in in_scene}
    for s in sorted(set(skin_of.values())):
        skin = doc.item("skins", s, f"skins[{s}]")
        nodes = skin.get("joints")
        if not isinstance(nodes, list) or not nodes:
            raise doc.fail(f"skins[{s}].joints", "a non-empty array of node indices", nodes)
        for k, j in enumerate(nodes):
            doc.item("nodes", j, f"skins[{s}].joints[{k}]")
            if j not in in_scene:
                raise doc.fail(f"skins[{s}].joints[{k}]", "a node in the scene", j)
        wanted.update(nodes)
    tops = [n for n in wanted if not _has_ancestor_in(n, wanted, parents)]
    if len(tops) > 1:
        root = _common_ancestor(tops, parents)
        if root is None:
            raise doc.fail(
                "skins", "joints in one tree (a common ancestor node)", f"roots {sorted(tops)}"
            )
        wanted.add(root)
    return [n for n in order if n in wanted]


def _has_ancestor_in(n: int, nodes: set[int], parents: list[int]) -> bool:
    p = parents[n]
    while p >= 0:
        if p in nodes:
            return True
        p = parents[p]
    return False


def _common_ancestor(nodes: list[int], parents: list[int]) -> int | None:
    def chain(n: int) -> list[int]:
        out = []
        while n >= 0:
            out.append(n)
            n = parents[n]
        return out[::-1]

    chains = [chain(n) for n in nodes]
    common = None
    for level in zip(*chains, strict=False):
        if len(set(level)) != 1:
            break
        common = level[0]
    return common


def _joints(
    doc: Document, joint_nodes: list[int], parents: list[int], world: dict[int, np.ndarray]
) -> tuple[list[CharacterJoint], dict[int, int]]:
    node_joint: dict[int, int] = {}
    joints: list[CharacterJoint] = []
    used: set[str] = set()
    tops = [n for n in joint_nodes if parents[n] < 0]
    if len(tops) > 1:  # a rigid scene with several root nodes: they hang from one scene root
        name = unique_name(
            "scene_root", {str(doc.json["nodes"][n].get("name")) for n in joint_nodes}
        )
        used.add(name)
        node_joint[-1] = 0
        joints.append(CharacterJoint(name, -1, -1, np.eye(4), "free"))  # the scene origin
    for n in joint_nodes:
        p = parents[n]
        while p >= 0 and p not in node_joint:
            p = parents[p]
        parent = node_joint.get(p, -1)
        if parent < 0 and len(tops) > 1:
            parent = 0
        elif parent < 0 and joints:
            raise doc.fail(f"nodes[{n}]", "joints in one tree", "a second root")
        m = world[n]
        if not np.all(np.isfinite(m)) or np.abs(m).max() > 1e9:
            raise doc.fail(f"nodes[{n}]", "a joint transform of finite size", "overflow")
        scale = np.linalg.norm(m[:3, :3], axis=0)
        if np.ptp(scale) > 1e-4 * max(float(scale.max()), 1e-12):
            raise doc.fail(
                f"nodes[{n}]", "uniform scale on a joint and its ancestors", scale.round(4).tolist()
            )
        raw = doc.json["nodes"][n].get("name")
        name = unique_name(raw if isinstance(raw, str) and raw else f"node{n}", used)
        node_joint[n] = len(joints)
        joints.append(CharacterJoint(name, parent, n, m, "free" if parent < 0 else "ball"))
    return joints, node_joint


def unique_name(name: str, used: set[str]) -> str:
    """``name``, or ``name.2``, ``name.3``… when it is taken; the result joins ``used``."""
    base, k = name, 1
    while name in used:
        k += 1
        name = f"{base}.{k}"
    used.add(name)
    return name


def _to_joint(joint: CharacterJoint) -> np.ndarray:
    """World (rig frame) → the joint's world-aligned rest frame: a translation."""
    m = np.eye(4)
    m[:3, 3] = -joint.position
    return m


def _skin_binds(
    doc: Document, s: int, node_joint: dict[int, int], joints: list[CharacterJoint]
) -> tuple[np.ndarray, np.ndarray]:
    skin = doc.json["skins"][s]
    nodes = skin["joints"]
    if "inverseBindMatrices" in skin:
        ibm = accessor(doc, skin["inverseBindMatrices"], f"skins[{s}].inverseBindMatrices")
        if ibm.shape != (len(nodes), 16):
            raise doc.fail(
                f"skins[{s}].inverseBindMatrices",
                f"{len(nodes)} MAT4 elements",
                f"{ibm.shape[0]}×{ibm.shape[1]}",
            )
        ibm = ibm.astype(float).reshape(-1, 4, 4).transpose(0, 2, 1)
    else:
        ibm = np.tile(np.eye(4), (len(nodes), 1, 1))
    slots = np.array([node_joint[n] for n in nodes], dtype=np.intp)
    bind = np.empty((len(nodes), 4, 4))
    for k, n in enumerate(nodes):
        m = ibm[k]
        if not np.all(np.isfinite(m)) or abs(np.linalg.det(m[:3, :3])) < 1e-12:
            raise doc.fail(
                f"skins[{s}].inverseBindMatrices[{k}]",
                "an invertible matrix",
                f"singular (joint node {n})",
            )
        # joint world at rest (rig frame, its own orientation) · inverse bind
        bind[k] = _to_joint(joints[node_joint[n]]) @ joints[node_joint[n]].rest @ m
    return slots, bind


def _mesh_instance(
    doc: Document,
    n: int,
    mesh_index: int,
    mesh: dict[str, Any],
    name: str,
    slots: np.ndarray,
    bind: np.ndarray,
    n_materials: int,
    skinned: bool,
) -> MeshInstance:
    at = f"meshes[{mesh_index}]"
    prims_json = mesh.get("primitives")
    if not isinstance(prims_json, list) or not prims_json:
        raise doc.fail(f"{at}.primitives", "a non-empty array", prims_json)
    prims: list[Primitive] = []
    n_targets = -1
    for k, p in enumerate(prims_json):
        prim = _primitive(doc, f"{at}.primitives[{k}]", p, len(slots), n_materials, skinned)
        if prim is None:
            continue
        t = 0 if prim.morph_positions is None else len(prim.morph_positions)
        if n_targets not in (-1, t):
            raise doc.fail(
                f"{at}.primitives[{k}].targets", f"{n_targets} targets like the others", t
            )
        n_targets = t
        prims.append(prim)
    n_targets = max(n_targets, 0)
    extras = mesh.get("extras")
    raw_names = extras.get("targetNames") if isinstance(extras, dict) else None
    if isinstance(raw_names, list) and len(raw_names) == n_targets:
        names = tuple(target_name(str(t)) for t in raw_names)
    else:
        names = tuple(str(t) for t in range(n_targets))
    weights = mesh.get("weights", [0.0] * n_targets)
    w = get_floats({"weights": weights}, "weights", n_targets, at, doc, ())
    return MeshInstance(name, n, tuple(prims), slots, bind, names, w, mesh_index, skinned)


def _primitive(
    doc: Document, at: str, p: Any, n_slots: int, n_materials: int, skinned: bool
) -> Primitive | None:
    if not isinstance(p, dict) or not isinstance(p.get("attributes"), dict):
        raise doc.fail(at, "an object with attributes", p)
    mode = p.get("mode", 4)
    if mode != 4:
        return None  # points and lines are not part of a character's surface
    if isinstance(p.get("extensions"), dict) and "KHR_draco_mesh_compression" in p["extensions"]:
        raise doc.fail(f"{at}.extensions", "uncompressed geometry", "KHR_draco_mesh_compression")
    attrs = p["attributes"]
    if "POSITION" not in attrs:
        raise doc.fail(f"{at}.attributes", "a POSITION attribute", sorted(attrs))
    pos = _attr(doc, attrs, "POSITION", at, 3)
    n = len(pos)

    def optional(name: str, width: Sequence[int]) -> np.ndarray | None:
        if name not in attrs:
            return None
        return _attr(doc, attrs, name, at, *width, count=n)

    normals = optional("NORMAL", (3,))
    uv = optional("TEXCOORD_0", (2,))
    colors = optional("COLOR_0", (3, 4))
    if colors is not None and colors.shape[1] == 3:
        colors = np.hstack([colors, np.ones((n, 1), dtype=np.float32)])
    influences = weights = None
    if skinned:
        sets = [k for k in range(8) if f"JOINTS_{k}" in attrs]
        if not sets:
            raise doc.fail(
                f"{at}.attributes", "JOINTS_0 and WEIGHTS_0 on a skinned mesh", sorted(attrs)
            )
        joints_parts, weight_parts = [], []
        for k in sets:
            ja = _attr(doc, attrs, f"JOINTS_{k}", at, 4, count=n, normalise=False)
            if f"WEIGHTS_{k}" not in attrs:
                raise doc.fail(f"{at}.attributes", f"WEIGHTS_{k} beside JOINTS_{k}", sorted(attrs))
            joints_parts.append(ja.astype(np.int64))
            weight_parts.append(_attr(doc, attrs, f"WEIGHTS_{k}", at, 4, count=n))
        influences = np.hstack(joints_parts)
        weights = np.hstack(weight_parts).astype(np.float32)
        if influences.size and (influences.min() < 0 or influences.max() >= n_slots):
            raise doc.fail(
                f"{at}.attributes.JOINTS_0", f"joint indices < {n_slots}", int(influences.max())
            )
        total = weights.sum(axis=1, keepdims=True)
        weights = np.where(total > 1e-8, weights / np.where(total > 1e-8, total, 1.0), 0.0).astype(
            np.float32
        )
        weights[total[:, 0] <= 1e-8, 0] = 1.0  # unweighted vertices ride on the first joint
    if "indices" in p:
        idx = accessor(doc, p["indices"], f"{at}.indices", normalise=False).reshape(-1)
        if idx.dtype.kind not in "u":
            raise doc.fail(f"{at}.indices", "unsigned integer indices", str(idx.dtype))
    else:
        idx = np.arange(n, dtype=np.uint32)
    if len(idx) % 3:
        raise doc.fail(f"{at}.indices", "a multiple of 3 indices (triangles)", len(idx))
    if len(idx) and int(idx.max()) >= n:
        raise doc.fail(f"{at}.indices", f"vertex indices < {n}", int(idx.max()))
    morph_p = morph_n = None
    targets = p.get("targets", [])
    if not isinstance(targets, list):
        raise doc.fail(f"{at}.targets", "an array", targets)
    if targets:
        mp, mn = [], []
        for t, target in enumerate(targets):
            if not isinstance(target, dict):
                raise doc.fail(f"{at}.targets[{t}]", "an object", target)
            tat = f"{at}.targets[{t}]"
            mp.append(
                _attr(doc, target, "POSITION", tat, 3, count=n)
                if "POSITION" in target
                else np.zeros((n, 3))
            )
            mn.append(
                _attr(doc, target, "NORMAL", tat, 3, count=n)
                if "NORMAL" in target
                else np.zeros((n, 3))
            )
        morph_p = np.array(mp, dtype=np.float32)
        morph_n = np.array(mn, dtype=np.float32) if any("NORMAL" in t for t in targets) else None
    material = p.get("material", -1)
    if material != -1:
        doc.item("materials", material, f"{at}.material")
    return Primitive(
        positions=pos.astype(np.float32),
        indices=idx.astype(np.uint32).reshape(-1, 3),
        normals=None if normals is None else normals.astype(np.float32),
        uv=None if uv is None else uv.astype(np.float32),
        colors=None if colors is None else colors.astype(np.float32),
        influences=influences,
        weights=weights,
        morph_positions=morph_p,
        morph_normals=morph_n,
        material=material,
    )


def _attr(
    doc: Document,
    attrs: dict[str, Any],
    name: str,
    at: str,
    *widths: int,
    count: int | None = None,
    normalise: bool = True,
) -> np.ndarray:
    arr = accessor(doc, attrs[name], f"{at}.attributes.{name}", normalise)
    if arr.shape[1] not in widths or (count is not None and len(arr) != count):
        want = "/".join(f"VEC{w}" if w > 1 else "SCALAR" for w in widths)
        expect = f"{count} {want}" if count is not None else want
        raise doc.fail(f"{at}.attributes.{name}", expect, f"{len(arr)}×{arr.shape[1]}")
    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
        raise doc.fail(f"{at}.attributes.{name}", "finite numbers", "NaN or infinity")
    return arr


def _materials(doc: Document) -> tuple[list[Material], list[Image]]:
    images: list[Image] = []
    for i, img in enumerate(doc.array("images")):
        at = f"images[{i}]"
        if not isinstance(img, dict):
            raise doc.fail(at, "an object", img)
        if "bufferView" in img:
            view = doc.item("bufferViews", img["bufferView"], f"{at}.bufferView")
            b = get_int(view, "buffer", at, doc)
            if not 0 <= b < len(doc.buffers):
                raise doc.fail(f"{at}.bufferView", "a view into a buffer", b)
            off, length = (
                get_int(view, "byteOffset", at, doc, 0),
                get_int(view, "byteLength", at, doc),
            )
            data = doc.buffers[b][off : off + length]
        elif isinstance(img.get("uri"), str):
            data = _uri_bytes(doc, img["uri"], f"{at}.uri")
        else:
            data = b""
        images.append(Image(str(img.get("mimeType", "")), data))
    out: list[Material] = []
    for i, m in enumerate(doc.array("materials")):
        at = f"materials[{i}]"
        if not isinstance(m, dict):
            raise doc.fail(at, "an object", m)
        pbr = m.get("pbrMetallicRoughness", {})
        pbr = pbr if isinstance(pbr, dict) else {}
        color = get_floats(
            pbr, "baseColorFactor", 4, f"{at}.pbrMetallicRoughness", doc, (1, 1, 1, 1)
        )
        texture, uv_set = -1, 0
        tex = pbr.get("baseColorTexture")
        if isinstance(tex, dict):
            t = doc.item(
                "textures", tex.get("index"), f"{at}.pbrMetallicRoughness.baseColorTexture.index"
            )
            source = t.get("source", -1)
            if isinstance(source, int) and 0 <= source < len(images):
                texture = source
            uv_set = tex.get("texCoord", 0) if isinstance(tex.get("texCoord"), int) else 0
        out.append(
            Material(
                name=str(m.get("name", f"material{i}")),
                base_color=(float(color[0]), float(color[1]), float(color[2]), float(color[3])),
                texture=texture,
                uv_set=uv_set,
                double_sided=m.get("doubleSided") is True,
                alpha_mode=str(m.get("alphaMode", "OPAQUE")),
            )
        )
    return out, images


def _unique_mesh_names(meshes: list[MeshInstance]) -> None:
    used: set[str] = set()
    for i, m in enumerate(meshes):
        name, k = m.name, 1
        while name in used:
            k += 1
            name = f"{m.name}_{k}"
        used.add(name)
        if name != m.name:
            meshes[i] = MeshInstance(
                name,
                m.node,
                m.primitives,
                m.joints,
                m.bind,
                m.target_names,
                m.weights,
                m.mesh,
                m.skinned,
            )


def rotation_y(degrees: float) -> np.ndarray:
    m = np.eye(4)
    c, s = math.cos(math.radians(degrees)), math.sin(math.radians(degrees))
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = c, s, -s, c
    return m

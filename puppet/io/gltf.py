"""glTF 2.0 export of a take: skeleton (nodes), skin, a skinned bone mesh, animation.

Joints become nodes (local translation = offset, rotation from the joint's
dofs at rest); the skin's inverse bind matrices are the inverted rest world
matrices; a small octahedral "bone" per joint, weighted fully to it, gives the
skin a mesh to deform (a skin needs one to be valid and visible). The
animation samples every frame: a LINEAR rotation channel (quaternions,
hemisphere-continuous) for each joint with rotation dofs, and a translation
channel for joints that translate. glTF's frame is the rig's: Y up, metres,
the character facing +Z.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pygltflib as g

from puppet.anim import quat
from puppet.errors import TakeError
from puppet.rig.fk import ForwardKinematics
from puppet.rig.pose import Pose
from puppet.rig.skeleton import DofKind, Skeleton

Array = npt.NDArray[np.float64]


class _Blob:
    """One binary buffer; each view aligned to 4 bytes."""

    def __init__(self, doc: g.GLTF2) -> None:
        self.doc = doc
        self.data = bytearray()

    def add(
        self,
        array: np.ndarray,
        kind: str,
        component: int,
        target: int | None = None,
        bounds: bool = False,
    ) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        raw = np.ascontiguousarray(array).tobytes()
        view = g.BufferView(buffer=0, byteOffset=len(self.data), byteLength=len(raw), target=target)
        self.data.extend(raw)
        self.doc.bufferViews.append(view)
        count = len(array)
        acc = g.Accessor(
            bufferView=len(self.doc.bufferViews) - 1,
            componentType=component,
            count=count,
            type=kind,
        )
        if bounds:
            flat = np.asarray(array, dtype=float).reshape(count, -1)
            acc.min = [float(v) for v in flat.min(axis=0)]
            acc.max = [float(v) for v in flat.max(axis=0)]
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1


def _bone_mesh(world: Array, skeleton: Skeleton) -> tuple[np.ndarray, ...]:
    """Octahedra from each joint towards its children (or a stub): positions, joints, weights, indices."""
    pos: list[Array] = []
    joints: list[int] = []
    idx: list[int] = []
    for j in range(skeleton.n_joints):
        head = world[j, :3, 3]
        kids = skeleton.children[j]
        tail = (
            np.mean([world[c, :3, 3] for c in kids], axis=0)
            if kids
            else head + np.array([0.0, 0.02, 0.0])
        )
        axis = tail - head
        length = float(np.linalg.norm(axis))
        if length < 1e-6:
            axis, length = np.array([0.0, 0.02, 0.0]), 0.02
            tail = head + axis
        d = axis / length
        side = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
        side /= np.linalg.norm(side)
        up = np.cross(d, side)
        w = 0.1 * length
        mid = head + axis * 0.2
        ring = [mid + w * side, mid + w * up, mid - w * side, mid - w * up]
        base = len(pos)
        pos += [head, *ring, tail]
        joints += [j] * 6
        for k in range(4):
            a, b = base + 1 + k, base + 1 + (k + 1) % 4
            idx += [base, b, a, a, b, base + 5]
    positions = np.array(pos, dtype=np.float32)
    joint_ids = np.zeros((len(joints), 4), dtype=np.uint16)
    joint_ids[:, 0] = joints
    weights = np.zeros((len(joints), 4), dtype=np.float32)
    weights[:, 0] = 1.0
    return positions, joint_ids, weights, np.array(idx, dtype=np.uint32)


def build_gltf(skeleton: Skeleton, times: Array, q: Array, name: str = "take") -> g.GLTF2:
    if len(times) == 0:
        raise TakeError("no frames to export")
    doc = g.GLTF2(asset=g.Asset(version="2.0", generator="puppet"))
    doc.buffers = [g.Buffer(byteLength=0)]
    blob = _Blob(doc)
    fk = ForwardKinematics(skeleton)
    n = skeleton.n_joints
    rest = Pose(skeleton)
    fk.compute(rest)
    local = np.tile(np.eye(4), (n, 1, 1))
    fk.local(rest.q, local)
    for j in range(n):
        m = local[j]
        r = quat.to_xyzw(quat.from_matrix(m[:3, :3]))
        doc.nodes.append(
            g.Node(
                name=skeleton.names[j],
                translation=[float(v) for v in m[:3, 3]],
                rotation=[float(v) for v in r],
                children=list(skeleton.children[j]) or None,
            )
        )
    roots = [int(i) for i in np.flatnonzero(skeleton.parents < 0)]
    ibm = np.linalg.inv(rest.world).transpose(0, 2, 1).astype(np.float32)  # column-major
    ibm_acc = blob.add(ibm.reshape(n, 16), g.MAT4, g.FLOAT)
    doc.skins = [
        g.Skin(name="rig", joints=list(range(n)), inverseBindMatrices=ibm_acc, skeleton=roots[0])
    ]
    positions, joint_ids, weights, indices = _bone_mesh(rest.world, skeleton)
    prim = g.Primitive(
        attributes=g.Attributes(
            POSITION=blob.add(positions, g.VEC3, g.FLOAT, g.ARRAY_BUFFER, bounds=True),
            JOINTS_0=blob.add(joint_ids, g.VEC4, g.UNSIGNED_SHORT, g.ARRAY_BUFFER),
            WEIGHTS_0=blob.add(weights, g.VEC4, g.FLOAT, g.ARRAY_BUFFER),
        ),
        indices=blob.add(indices, g.SCALAR, g.UNSIGNED_INT, g.ELEMENT_ARRAY_BUFFER),
    )
    doc.meshes = [g.Mesh(name="bones", primitives=[prim])]
    doc.nodes.append(g.Node(name="bones", mesh=0, skin=0))
    doc.scenes = [g.Scene(nodes=[*roots, n])]
    doc.scene = 0

    t = np.asarray(times, dtype=np.float32) - np.float32(times[0])
    t_acc = blob.add(t.reshape(-1, 1), g.SCALAR, g.FLOAT, bounds=True)
    local = np.tile(np.eye(4), (n, 1, 1))
    mats = np.empty((len(q), n, 4, 4))
    for f in range(len(q)):
        fk.local(q[f], local)
        mats[f] = local
    anim = g.Animation(name=name, channels=[], samplers=[])
    for j in range(n):
        kinds = skeleton.dof_kind[skeleton.dof_slices[j]]
        if np.any(kinds == DofKind.ROTATION):
            r = quat.hemisphere_continuous(quat.from_matrix(mats[:, j, :3, :3]))
            out = blob.add(quat.to_xyzw(r).astype(np.float32), g.VEC4, g.FLOAT)
            anim.samplers.append(
                g.AnimationSampler(input=t_acc, output=out, interpolation="LINEAR")
            )
            anim.channels.append(
                g.AnimationChannel(
                    sampler=len(anim.samplers) - 1,
                    target=g.AnimationChannelTarget(node=j, path="rotation"),
                )
            )
        if np.any(kinds == DofKind.TRANSLATION):
            out = blob.add(mats[:, j, :3, 3].astype(np.float32), g.VEC3, g.FLOAT)
            anim.samplers.append(
                g.AnimationSampler(input=t_acc, output=out, interpolation="LINEAR")
            )
            anim.channels.append(
                g.AnimationChannel(
                    sampler=len(anim.samplers) - 1,
                    target=g.AnimationChannelTarget(node=j, path="translation"),
                )
            )
    if anim.channels:
        doc.animations = [anim]
    while len(blob.data) % 4:
        blob.data.append(0)
    doc.buffers[0].byteLength = len(blob.data)
    doc.set_binary_blob(bytes(blob.data))
    return doc


def write_gltf(
    skeleton: Skeleton, times: Array, q: Array, path: str | Path, name: str = "take"
) -> None:
    """``.glb`` (binary) or ``.gltf`` (JSON with the buffer embedded as a data URI)."""
    p = Path(path)
    doc = build_gltf(skeleton, times, q, name)
    if p.suffix.lower() == ".glb":
        doc.save_binary(str(p))
        return
    data = doc.binary_blob()
    doc.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(data).decode()
    doc._glb_data = None
    doc.save_json(str(p))

"""Retargeting: motion of one skeleton onto another (proportions, rest pose, names, joint axes).

Joints pair up through the humanoid bones both skeletons map
(:mod:`puppet.take.bonemaps`). For each pair the transfer is in world space:

* at rest (``rest_q``) each skeleton's bone has a world orientation ``S₀`` /
  ``T₀`` and points at its mapped children. An alignment ``A`` turns the
  source's rest bone onto the target's (its child directions by Kabsch; a bone
  with one child by that direction and the body's forward axis; a leaf keeps
  its parent's), so a T-pose source drives an A-pose target;
* a source frame's world rotation ``S`` is the delta ``D = S·S₀⁻¹·A⁻¹`` from
  that aligned rest, and the target bone's world rotation is ``D·T₀``: per
  pair the constant ``C = S₀⁻¹·A⁻¹·T₀`` and ``T = S·C``;
* parents first, each target joint's local rotation is its parent's actual
  world rotation inverted times its wanted one, projected onto its dofs
  (a ball: Euler angles in its order; a hinge: the twist about its axis;
  limits clamp), so what a joint cannot do is not passed on to its children.
  Unmapped target joints keep their rest values;
* the hips' translation is the source's scaled by the ratio of hip heights
  (the leg length), heights measured from each side's floor.

Each side has its own up axis (:mod:`puppet.take.upaxis`: named, or read off
the rest pose). The source is first carried into the target's world by the
turn ``W`` taking its up and forward onto the target's: rest and frames alike,
so every world delta from rest reaches the target conjugated by ``W``
(``W·S·S₀⁻¹·W⁻¹``). Heights, floors and hip heights are measured along each
side's own up.

Everything runs on whole clips at once (:mod:`puppet.rig.clipfk`,
:mod:`puppet.anim.rotbatch`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from puppet.anim import rotbatch
from puppet.errors import TakeError
from puppet.humanoid import HUMAN_PARENT
from puppet.rig.clipfk import ClipKinematics
from puppet.rig.skeleton import DofKind, Skeleton
from puppet.take import upaxis

Array = npt.NDArray[np.float64]

FEET = ("LeftFoot", "RightFoot", "LeftToes", "RightToes")
_SIDES = (("LeftUpperLeg", "RightUpperLeg"), ("LeftUpperArm", "RightUpperArm"),
          ("LeftShoulder", "RightShoulder"), ("LeftFoot", "RightFoot"))  # fmt: skip


HELD_EPS = 1e-9  # radians past a limit that are rounding, not a pose the rig cannot take


class RetargetError(TakeError):
    """The two skeletons cannot be paired (no common bones, a bad map)."""


@dataclass(frozen=True)
class Pair:
    bone: str
    source: int  # joint index in the source skeleton
    target: int  # joint index in the target skeleton


@dataclass
class Result:
    """A retargeted clip: target joint values and what happened on the way."""

    q: Array  # (frames, target dofs)
    rotations: Array  # target world rotations (frames, joints, 3, 3), as solved
    positions: Array  # target world positions (frames, joints, 3)
    clamped: int = 0  # dof samples that limits held
    notes: list[str] = field(default_factory=list)


class Retargeter:
    """Precomputed rest alignment between two skeletons; :meth:`run` maps a clip."""

    def __init__(
        self,
        source: Skeleton,
        target: Skeleton,
        source_map: Mapping[str, str],
        target_map: Mapping[str, str],
        *,
        clamp: bool = True,
        face_forward: bool = False,
        source_up: str = "auto",
        target_up: str = "auto",
    ) -> None:
        self.source, self.target, self.clamp = source, target, clamp
        self.face_forward = face_forward
        for key, value in (("source_up", source_up), ("target_up", target_up)):
            if value not in upaxis.UP_NAMES:
                raise RetargetError(
                    f"{key}: expected one of {', '.join(upaxis.UP_NAMES)}, found {value!r}"
                )
        for side, sk, m in (("source", source, source_map), ("target", target, target_map)):
            for bone, joint in m.items():
                if joint not in sk.index:
                    raise RetargetError(f"{side} map: {bone} = {joint!r} is not a joint of the rig")
        bones = [b for b in HUMAN_PARENT if b in source_map and b in target_map]
        pairs = [Pair(b, source.index[source_map[b]], target.index[target_map[b]]) for b in bones]
        if not pairs:
            raise RetargetError(
                "no humanoid bone is mapped on both skeletons "
                f"(source maps {len(source_map)}, target {len(target_map)})"
            )
        used_t = [p.target for p in pairs]
        if len(set(used_t)) != len(used_t):
            raise RetargetError("the target map gives one joint to two bones")
        self.pairs = sorted(pairs, key=lambda p: p.target)
        self.by_bone = {p.bone: p for p in self.pairs}
        self.source_fk = ClipKinematics(source)
        self.target_fk = ClipKinematics(target)
        s_rot, s_pos = self.source_fk.world(source.rest_q[None])
        t_rot, t_pos = self.target_fk.world(target.rest_q[None])
        self.source_rest = (s_rot[0], s_pos[0])
        self.target_rest = (t_rot[0], t_pos[0])
        self.target_rest_local = self.target_fk.local_rotations(target.rest_q[None])  # (3,3,n,1)
        self.notes: list[str] = []
        self.source_up = self._up("source", source_up, s_pos[0], self.source_of)
        self.target_up = self._up("target", target_up, t_pos[0], self.target_of)
        # the source's world onto the target's: a signed permutation, exactly I for one up
        self.world_turn = upaxis.world_turn(self.source_up, self.target_up)
        self._turn = None if np.array_equal(self.world_turn, np.eye(3)) else self.world_turn
        w = self.world_turn
        self._source_rest_w = (w @ s_rot[0], s_pos[0] @ w.T)  # the source's rest, target world
        self.alignment = self._alignments()
        const = np.empty((len(self.pairs), 3, 3))
        s_rot_w = self._source_rest_w[0]
        for k, p in enumerate(self.pairs):
            const[k] = s_rot_w[p.source].T @ self.alignment[k].T @ t_rot[0, p.target]
        self.const = const
        self._const_soa = rotbatch.to_soa(const)[..., None]  # (3, 3, pairs, 1)
        self._plan()

    @property
    def source_of(self) -> dict[str, int]:
        """Humanoid bone → source joint, for the paired bones."""
        return {p.bone: p.source for p in self.pairs}

    @property
    def target_of(self) -> dict[str, int]:
        """Humanoid bone → target joint, for the paired bones."""
        return {p.bone: p.target for p in self.pairs}

    # ------------------------------------------------------------------ rest alignment

    def _up(self, side: str, name: str, pos: Array, joint_of: Mapping[str, int]) -> Array:
        """One side's up: the named axis, else read off its rest pose (+Y, noted, if unclear)."""
        if name != "auto":
            return upaxis.up_vector(name)
        up, why = upaxis.detect_up(pos, joint_of)
        if why:
            self.notes.append(
                f"{side} up axis not detected ({why}): taking y "
                f"(set [retarget] {side}_up or --{side}-up)"
            )
        return up

    def _body(self, pos: Array, joint_of: Mapping[str, int], up: Array) -> tuple[Array, Array]:
        """(forward, up) of a skeleton at rest: left from paired sides, across ``up``."""
        left = upaxis.world_frame(up) @ np.array([1.0, 0.0, 0.0])
        for lb, rb in _SIDES:
            if lb in joint_of and rb in joint_of:
                v = pos[joint_of[lb]] - pos[joint_of[rb]]
                v = v - (v @ up) * up
                if np.linalg.norm(v) > 1e-6:
                    left = v / np.linalg.norm(v)
                    break
        return np.cross(left, up), up

    def _alignments(self) -> Array:
        turn = self.world_turn
        s_pos, t_pos = self._source_rest_w[1], self.target_rest[1]
        s_of, t_of = self.source_of, self.target_of
        # the source's body axes in its own world (face_forward turns there), then the target's
        self.source_forward = self._body(self.source_rest[1], s_of, self.source_up)[0]
        s_fwd, s_up = turn @ self.source_forward, turn @ self.source_up
        t_fwd, t_up = self._body(t_pos, t_of, self.target_up)
        body = rotbatch.triad(t_fwd, t_up) @ rotbatch.triad(s_fwd, s_up).T
        index = {p.bone: k for k, p in enumerate(self.pairs)}
        out = np.empty((len(self.pairs), 3, 3))
        # humanoid order is parents first, so a leaf's parent is aligned before it
        for k, p in sorted(enumerate(self.pairs), key=lambda kp: _rank(kp[1].bone)):
            kids = [c for c in self.pairs if _mapped_parent(c.bone, index) == p.bone]
            src, dst = [], []
            for c in kids:
                ds = s_pos[c.source] - s_pos[p.source]
                dt = t_pos[c.target] - t_pos[p.target]
                if np.linalg.norm(ds) > 1e-6 and np.linalg.norm(dt) > 1e-6:
                    src.append(ds / np.linalg.norm(ds))
                    dst.append(dt / np.linalg.norm(dt))
            if len(src) >= 2:
                w = [1.0] * len(src) + [0.1]
                out[k] = rotbatch.best_rotation([*src, s_fwd], [*dst, t_fwd], w)
            elif len(src) == 1:
                ds, dt = src[0], dst[0]
                # the body axis least parallel to the bone on both sides fixes the twist
                axes = [
                    (s_fwd, t_fwd),
                    (s_up, t_up),
                    (np.cross(s_up, s_fwd), np.cross(t_up, t_fwd)),
                ]
                sa, ta = min(axes, key=lambda st: max(abs(ds @ st[0]), abs(dt @ st[1])))
                out[k] = rotbatch.triad(dt, ta) @ rotbatch.triad(ds, sa).T
            else:
                up = _mapped_parent(p.bone, index)
                out[k] = out[index[up]] if up is not None else body
        return out

    # ------------------------------------------------------------------ the solve plan

    def _plan(self) -> None:
        tgt = self.target
        pair_of = {p.target: k for k, p in enumerate(self.pairs)}
        self._levels: list[dict[str, np.ndarray]] = []
        rot_dofs = self.target_fk.rot_dofs
        hips = self.by_bone.get("Hips")
        for level in tgt.levels:
            where = {int(j): i for i, j in enumerate(level)}
            mapped = np.array([j for j in level if j in pair_of], dtype=np.intp)
            free = np.array([j for j in level if j not in pair_of], dtype=np.intp)
            root = where.get(hips.target, -1) if hips is not None else -1
            self._levels.append(
                {
                    "mapped": mapped,
                    "pair": np.array([pair_of[j] for j in mapped], dtype=np.intp),
                    "free": free,
                    "i_mapped": np.array([where[int(j)] for j in mapped], dtype=np.intp),
                    "i_free": np.array([where[int(j)] for j in free], dtype=np.intp),
                    "i_root": np.array(root),
                }
            )
        self._rot_dofs = rot_dofs
        self._group_cache: dict[tuple[int, ...], list[_Group]] = {}
        # root translation: the hips pair's translation dofs, solved by least squares
        self._root: tuple[int, np.ndarray, Array] | None = None
        hips = self.by_bone.get("Hips")
        if hips is not None:
            sl = tgt.dof_slices[hips.target]
            trans = np.array(
                [d for d in range(sl.start, sl.stop) if tgt.dof_kind[d] == DofKind.TRANSLATION],
                dtype=np.intp,
            )
            if len(trans):
                self._root = (hips.target, trans, np.linalg.pinv(tgt.dof_axis[trans].T))
        self.height_ratio = self._height_ratio()

    def _height_ratio(self) -> float:
        s = _hip_height(self.source_rest[1], self.source_of, self.source_up)
        t = _hip_height(self.target_rest[1], self.target_of, self.target_up)
        if s is None or t is None or s < 1e-6:
            return 1.0
        return t / s

    # ------------------------------------------------------------------ running

    def run(self, q_source: Array) -> Result:
        """Target joint values for source frames ``q_source (frames, source dofs)``.

        Rotations are entries first inside (``(3, 3, joints, frames)``, see
        :func:`puppet.anim.rotbatch.soa_mul`): every product is elementwise over
        all frames and the joints of a level at once.
        """
        qs = np.asarray(q_source, dtype=float).reshape(-1, self.source.n_dofs)
        f = len(qs)
        tgt = self.target
        if f == 0:
            n = tgt.n_joints
            return Result(np.zeros((0, tgt.n_dofs)), np.zeros((0, n, 3, 3)), np.zeros((0, n, 3)))
        s_rot, s_pos = self.source_fk.world_soa(qs)
        src_idx = np.array([p.source for p in self.pairs], dtype=np.intp)
        s_sel = s_rot[:, :, src_idx]
        placed = self._placement(s_rot, s_pos)
        if placed is not None:  # into the target's world (and turned to face forward)
            turn, shift = placed
            turn_soa = rotbatch.to_soa(turn)[..., None, None]
            s_sel = rotbatch.soa_mul(turn_soa, s_sel)
            s_pos = rotbatch.soa_apply(turn_soa, s_pos) + shift[:, None, None]
        wanted = rotbatch.soa_mul(s_sel, self._const_soa)  # (3, 3, pairs, frames)
        del s_sel, s_rot  # big: freed before the level loop allocates its own
        q = np.empty((f, tgt.n_dofs))
        q[:] = tgt.rest_q
        rot = np.empty((3, 3, tgt.n_joints, f))
        pos = np.empty((3, tgt.n_joints, f))
        local_pos = self.target_fk.local_positions(q)
        root_pos = self._root_positions(s_pos) if self._root is not None else None
        clamped = 0
        for depth, plan in enumerate(self._levels):
            level = tgt.levels[depth]
            if depth == 0:
                parent_rot = np.zeros((3, 3, len(level), 1))
                for i in range(3):
                    parent_rot[i, i] = 1.0
                parent_pos = np.zeros((3, len(level), 1))
            else:
                up = tgt.parents[level]
                parent_rot, parent_pos = rot[:, :, up], pos[:, up]
            mapped, free = plan["mapped"], plan["free"]
            if len(free):
                i_free = plan["i_free"]
                rot[:, :, free] = rotbatch.soa_mul(
                    parent_rot[:, :, i_free], self.target_rest_local[:, :, free]
                )
            if len(mapped):
                i_m = plan["i_mapped"]
                w = wanted[:, :, plan["pair"]]
                local = rotbatch.soa_mul(parent_rot[:, :, i_m], w, transpose_a=True)
                actual, exact, n_clamped = self.to_dofs(mapped, local, q)
                clamped += n_clamped
                rot[:, :, mapped] = w  # an exact Euler split: parent · local is what was wanted
                for k in np.flatnonzero(~exact):
                    rot[:, :, mapped[k]] = rotbatch.soa_mul(
                        parent_rot[:, :, i_m[k]], actual[:, :, k]
                    )
            if root_pos is not None and self._root is not None and plan["i_root"] >= 0:
                i_root = int(plan["i_root"])
                self._solve_root(
                    root_pos, parent_rot[:, :, i_root], parent_pos[:, i_root], q, local_pos
                )
            pos[:, level] = parent_pos + rotbatch.soa_apply(parent_rot, local_pos[:, level])
        notes = list(self.notes)
        if self.by_bone.get("Hips") is not None and self._root is None:
            notes.append("the target's hips have no translation dofs: the root stays in place")
        rot_fj = np.moveaxis(rot, (0, 1, 2, 3), (2, 3, 1, 0))
        return Result(q, rot_fj, np.moveaxis(pos, (0, 1, 2), (2, 1, 0)), clamped, notes)

    def _placement(self, s_rot: Array, s_pos: Array) -> tuple[Array, Array] | None:
        """``(turn, shift)`` placing source world points ``p`` at ``turn·p + shift`` in the
        target's world: the turn between the worlds, after (with ``face_forward``) the turn
        about the source's up through its first frame's hips that starts it facing the way it
        faces at rest (a rig that cannot turn far still follows). None: nothing to do."""
        hips = self.by_bone.get("Hips")
        if not self.face_forward or hips is None:
            return None if self._turn is None else (self._turn, np.zeros(3))
        up, ref = self.source_up, self.source_forward
        rest = self.source_rest[0][hips.source]
        now = rotbatch.from_soa(s_rot[:, :, hips.source, 0])
        fwd = now @ rest.T @ ref
        face = rotbatch.axis_angle(up, -np.arctan2(np.cross(ref, fwd) @ up, ref @ fwd))
        pivot = s_pos[:, hips.source, 0]
        pivot = pivot - (pivot @ up) * up
        w = self.world_turn
        return w @ face, w @ (pivot - face @ pivot)

    def _groups(self, joints: npt.NDArray[np.intp]) -> list[_Group]:
        """``joints`` split by how their dofs are read off a rotation (cached)."""
        key = tuple(int(j) for j in joints)
        found = self._group_cache.get(key)
        if found is not None:
            return found
        tgt = self.target
        kinds: dict[tuple[object, ...], list[int]] = {}
        for k, j in enumerate(key):
            dofs = self._rot_dofs[j]
            if len(dofs) == 3:
                order = "".join("xyz"[int(np.argmax(np.abs(tgt.dof_axis[d])))] for d in dofs)
                kinds.setdefault(("ball", order), []).append(k)
            elif len(dofs) == 1:
                kinds.setdefault(("hinge",), []).append(k)
            else:
                kinds.setdefault(("none",), []).append(k)
        groups = []
        for kind, ks in kinds.items():
            table = np.array([self._rot_dofs[key[k]] for k in ks], dtype=np.intp)
            table = table.reshape(len(ks), -1)
            groups.append(
                _Group(
                    str(kind[0]), str(kind[1]) if len(kind) > 1 else "", np.array(ks), table,
                    tgt.dof_axis[table], tgt.lower[table][:, None], tgt.upper[table][:, None],
                )
            )  # fmt: skip
        self._group_cache[key] = groups
        return groups

    def to_dofs(
        self, joints: npt.NDArray[np.intp], local: Array, q: Array, near: bool = False
    ) -> tuple[Array, npt.NDArray[np.bool_], int]:
        """Write the dofs of ``joints`` into ``q (frames, dofs)`` from wanted local
        rotations ``local`` (entries first, ``(3, 3, joints, frames)``).

        Returns the rotations the dofs make (entries first), which joints make the
        wanted ones exactly (a ball within its limits), and how many dof samples
        limits held. Angles are unwrapped along the frames, or with ``near`` kept
        within π of the values already in ``q`` (frames that need not be consecutive).
        """
        f = local.shape[-1]
        actual = local
        exact = np.ones(len(joints), dtype=bool)
        clamped = 0
        for g in self._groups(joints):
            if g.kind == "none":
                exact[g.index] = False
                continue
            m = local[:, :, g.index]
            if g.kind == "ball":
                values = rotbatch.soa_euler_angles(m, g.order)  # (k, frames, 3)
            else:
                values = rotbatch.soa_twist_angle(m, g.axes[:, 0].T[:, :, None])[..., None]
                exact[g.index] = False
            if near:
                old = q[:, g.dofs].transpose(1, 0, 2)
                values = old + (values - old + np.pi) % (2.0 * np.pi) - np.pi
            elif values.shape[1] > 1 and np.abs(np.diff(values, axis=1)).max() > np.pi:
                values = rotbatch.unwrap(values, axis=1)
            if self.clamp and g.limited:
                below, above = values < g.lower, values > g.upper
                if below.any() or above.any():
                    held = (values < g.lower - HELD_EPS) | (values > g.upper + HELD_EPS)
                    clamped += int(held.sum())
                    exact[g.index[held.any(axis=(1, 2))]] = False
                    values = np.clip(values, g.lower, g.upper)  # rounding past a limit too
            q[:, g.dofs.reshape(-1)] = values.transpose(1, 0, 2).reshape(f, -1)
        if not exact.all():
            actual = local.copy()
            fk = self.target_fk
            for k in np.flatnonzero(~exact):
                dofs = np.array(self._rot_dofs[int(joints[k])], dtype=np.intp)
                if len(dofs):
                    r = fk.joint_rotation(dofs, self.target.dof_axis[dofs], q)
                    actual[:, :, k] = rotbatch.to_soa(r)
                else:
                    actual[:, :, k] = np.eye(3)[:, :, None]
        return actual, exact, clamped

    def _root_positions(self, s_pos: Array) -> Array:
        """World positions of the target hips: the source's (in the target's world), scaled
        across from the rest hips and up from each floor."""
        hips = self.by_bone["Hips"]
        s_of, t_of = self.source_of, self.target_of
        up = self.target_up  # the source's up too, once in the target's world
        feet_s = [s_of[b] for b in FEET if b in s_of] or list(range(self.source.n_joints))
        feet_t = [t_of[b] for b in FEET if b in t_of] or list(range(self.target.n_joints))
        floor_s = float(np.min(np.einsum("i,i...->...", up, s_pos[:, feet_s])))
        floor_t = float(np.min(self.target_rest[1][feet_t] @ up))
        ratio = self.height_ratio
        p = s_pos[:, hips.source].T  # (frames, 3)
        rest_s, rest_t = self._source_rest_w[1][hips.source], self.target_rest[1][hips.target]
        out = rest_t + ratio * (p - rest_s)
        height = floor_t + ratio * (p @ up - floor_s)
        out += (height - out @ up)[:, None] * up
        return out

    def _solve_root(
        self, world: Array, parent_rot: Array, parent_pos: Array, q: Array, local_pos: Array
    ) -> None:
        assert self._root is not None
        joint, trans, pinv = self._root
        # entries first: parent_rot (3, 3, frames), parent_pos (3, frames); world (frames, 3)
        inside = rotbatch.soa_apply(np.swapaxes(parent_rot, 0, 1), world.T - parent_pos)
        t = inside.T - self.target.offsets[joint]
        q[:, trans] = t @ pinv.T
        local_pos[:, joint] = (
            self.target.offsets[joint] + q[:, trans] @ self.target.dof_axis[trans]
        ).T


@dataclass(frozen=True)
class _Group:
    """Joints whose dofs are read off alike: balls of one Euler order, or hinges."""

    kind: str  # ball | hinge | none
    order: str
    index: npt.NDArray[np.intp]  # into the joints handed to to_dofs
    dofs: npt.NDArray[np.intp]  # (joints, dofs per joint)
    axes: Array  # (joints, dofs per joint, 3)
    lower: Array  # (joints, 1, dofs per joint)
    upper: Array

    @property
    def limited(self) -> bool:
        return bool(np.isfinite(self.lower).any() or np.isfinite(self.upper).any())


def _rank(bone: str) -> int:
    depth, up = 0, HUMAN_PARENT.get(bone)
    while up is not None:
        depth, up = depth + 1, HUMAN_PARENT.get(up)
    return depth


def _mapped_parent(bone: str, mapped: Mapping[str, object]) -> str | None:
    up = HUMAN_PARENT.get(bone)
    while up is not None and up not in mapped:
        up = HUMAN_PARENT.get(up)
    return up


def _hip_height(pos: Array, joint_of: Mapping[str, int], up: Array = upaxis.Y_UP) -> float | None:
    """Height of the hips above the feet at rest, along ``up`` (else the legs' length)."""
    if "Hips" not in joint_of:
        return None
    hips = pos[joint_of["Hips"]]
    feet = [joint_of[b] for b in ("LeftFoot", "RightFoot") if b in joint_of]
    if feet:
        return float(hips @ up - np.mean(pos[feet] @ up))
    for side in ("Left", "Right"):
        chain = [f"{side}UpperLeg", f"{side}LowerLeg"]
        if all(b in joint_of for b in chain):
            a, b = pos[joint_of[chain[0]]], pos[joint_of[chain[1]]]
            return float(2.0 * np.linalg.norm(a - b))
    return None

"""The spring chains' whole tick in plain floats: the sub-steps, then the joint values.

The same model as :mod:`puppet.dynamics.sim` (its docstring has the
physics) and the same read-back as :mod:`puppet.dynamics.stage`, written one
particle, one bone and one capsule at a time. Compiled (``PUPPET_COMPILE=1``)
these loops run as C on unboxed floats — every particle and bone is an
object whose float fields mypyc stores unboxed — and a tick costs a fraction
of the numpy path's, whose cost is its number of calls (this serves
``dynamics_us_per_tick``). From source it is far slower, so the pure build
runs the numpy path; the two are property-tested equal
(``tests/dynamics/test_dynamics_kernel.py``).

The animated world matrices come as :class:`~puppet.rig.subtree.Frame`
objects (the chains' own from :class:`~puppet.rig.subtree.SubtreeFK`);
the joint values go into the pose's dof values, a list.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Final

from puppet.dynamics.sim import MAX_SUBSTEPS, ChainParams
from puppet.rig.skeleton import JointKind, Skeleton
from puppet.rig.subtree import Frame

_EPS: Final = 1e-12
_TAU: Final = 2.0 * math.pi
# called through these names, not looked up on ``math`` each time (no native atan2, asin)
_ATAN2: Final = math.atan2
_ASIN: Final = math.asin
# an Euler order's axes, left to right (the numpy stage reads this table too)
EULER_AXES: dict[str, tuple[int, int, int]] = {
    o: ("xyz".index(o[0]), "xyz".index(o[1]), "xyz".index(o[2]))
    for o in ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
}


class Mat3:
    """A 3×3 matrix, row-major fields (unboxed when compiled)."""

    def __init__(self) -> None:
        self.m00, self.m01, self.m02 = 1.0, 0.0, 0.0
        self.m10, self.m11, self.m12 = 0.0, 1.0, 0.0
        self.m20, self.m21, self.m22 = 0.0, 0.0, 1.0

    def read(self, f: Frame) -> None:
        """The rotation of ``f``."""
        self.m00, self.m01, self.m02 = f.r00, f.r01, f.r02
        self.m10, self.m11, self.m12 = f.r10, f.r11, f.r12
        self.m20, self.m21, self.m22 = f.r20, f.r21, f.r22

    def at(self, i: int, j: int) -> float:
        if i == 0:
            return self.m00 if j == 0 else self.m01 if j == 1 else self.m02
        if i == 1:
            return self.m10 if j == 0 else self.m11 if j == 1 else self.m12
        return self.m20 if j == 0 else self.m21 if j == 1 else self.m22


class Particle:
    def __init__(self) -> None:
        self.x, self.y, self.z = 0.0, 0.0, 0.0  # now
        self.px, self.py, self.pz = 0.0, 0.0, 0.0  # the sub-step before
        self.ex, self.ey, self.ez = 0.0, 0.0, 0.0  # predicted
        self.dx, self.dy, self.dz = 0.0, 0.0, 0.0  # the capsules' pushes
        self.hit = False


class Capsule:
    """A collider's segment: its ends in its joint's frame, and in the world at the last
    tick (``p``, ``q``), this tick (``r``, ``s``) and the sub-step being run."""

    def __init__(self, frame: Frame, offset: Sequence[float], end: Sequence[float]) -> None:
        self.frame = frame
        self.ox, self.oy, self.oz = float(offset[0]), float(offset[1]), float(offset[2])
        self.tx, self.ty, self.tz = float(end[0]), float(end[1]), float(end[2])
        self.px, self.py, self.pz, self.qx, self.qy, self.qz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        self.rx, self.ry, self.rz, self.sx, self.sy, self.sz = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        self.ax, self.ay, self.az = 0.0, 0.0, 0.0
        self.bx, self.by, self.bz = 0.0, 0.0, 0.0  # the axis, from one end to the other
        self.inv = 0.0  # 1 / |axis|²

    def read(self) -> None:
        """This tick's ends, from its joint's frame; the last tick's are kept."""
        self.px, self.py, self.pz = self.rx, self.ry, self.rz
        self.qx, self.qy, self.qz = self.sx, self.sy, self.sz
        f = self.frame
        ox, oy, oz, tx, ty, tz = self.ox, self.oy, self.oz, self.tx, self.ty, self.tz
        self.rx = f.r00 * ox + f.r01 * oy + f.r02 * oz + f.tx
        self.sx = f.r00 * tx + f.r01 * ty + f.r02 * tz + f.tx
        self.ry = f.r10 * ox + f.r11 * oy + f.r12 * oz + f.ty
        self.sy = f.r10 * tx + f.r11 * ty + f.r12 * tz + f.ty
        self.rz = f.r20 * ox + f.r21 * oy + f.r22 * oz + f.tz
        self.sz = f.r20 * tx + f.r21 * ty + f.r22 * tz + f.tz

    def at(self, f: float) -> None:
        """The segment a fraction ``f`` of the way from the last tick to this one."""
        self.ax = ax = self.px + f * (self.rx - self.px)
        self.ay = ay = self.py + f * (self.ry - self.py)
        self.az = az = self.pz + f * (self.rz - self.pz)
        self.bx = bx = self.qx + f * (self.sx - self.qx) - ax
        self.by = by = self.qy + f * (self.sy - self.qy) - ay
        self.bz = bz = self.qz + f * (self.sz - self.qz) - az
        self.inv = 1.0 / max(bx * bx + by * by + bz * bz, _EPS)


class Contact:
    """A capsule one chain hits, at the distance its particles meet it."""

    def __init__(self, capsule: Capsule, distance: float) -> None:
        self.capsule = capsule
        self.r = distance
        self.r2 = distance * distance


class Bone:
    """One swinging joint: the bone from particle n to n + 1, and its dofs."""

    def __init__(self, skeleton: Skeleton, joint: int, frame: Frame, child: Frame, length: float):
        self.frame, self.child = frame, child  # the world matrices of the joint and its child
        self.length = length
        self.b0x, self.b0y, self.b0z = 0.0, 0.0, 0.0  # the animated vector at the last tick
        self.b1x, self.b1y, self.b1z = 0.0, 0.0, 0.0  # … at this tick
        self.bx, self.by, self.bz = 0.0, 0.0, 0.0  # … in the sub-step (carried: VRM)
        spec = skeleton.joints[joint]
        dofs = skeleton.dof_slices[joint]
        self.q0 = int(dofs.start)
        lo = [float(v) for v in skeleton.lower[dofs]] + [0.0, 0.0]
        hi = [float(v) for v in skeleton.upper[dofs]] + [0.0, 0.0]
        self.lo0, self.lo1, self.lo2 = lo[0], lo[1], lo[2]
        self.hi0, self.hi1, self.hi2 = hi[0], hi[1], hi[2]
        self.hinge = spec.kind is JointKind.HINGE
        axis = skeleton.dof_axis[dofs.start].tolist()
        self.hx, self.hy, self.hz = float(axis[0]), float(axis[1]), float(axis[2])
        i, j, k = EULER_AXES[spec.order] if not self.hinge else (0, 1, 2)
        self.i, self.j, self.k = i, j, k
        self.sign = 1.0 if (j - i) % 3 == 1 else -1.0
        self.turn = Mat3()  # from the animated bone to the simulated one
        self.rot = Mat3()  # the simulated world rotation
        self.local = Mat3()


class Chain:
    def __init__(self, params: ChainParams, h: float, root_parent: Frame, bones: list[Bone]):
        m = len(params.lengths)
        self.particles = [Particle() for _ in range(m + 1)]
        self.bones = bones
        self.contacts: list[Contact] = []
        self.damp = math.exp(-params.drag / params.mass * h)
        self.kh2 = params.stiffness / params.mass * h * h
        self.gx = params.gravity[0] * h * h
        self.gy = params.gravity[1] * h * h
        self.gz = params.gravity[2] * h * h
        self.has_floor = params.ground is not None
        self.floor = params.radius + (params.ground if params.ground is not None else 0.0)
        self.follow = params.follow_parent
        reach = float(sum(params.lengths))
        self.reach2 = reach * reach
        self.root_parent = root_parent  # the root joint's parent's world matrix
        self.a0x, self.a0y, self.a0z = 0.0, 0.0, 0.0  # the anchor at the last tick
        self.a1x, self.a1y, self.a1z = 0.0, 0.0, 0.0  # … at this tick
        self.parent_rot = Mat3()
        self.anim = Mat3()

    def reset(self) -> None:
        """At the animated pose (this tick's), at rest."""
        x, y, z = self.a1x, self.a1y, self.a1z
        p = self.particles[0]
        p.x, p.y, p.z, p.px, p.py, p.pz = x, y, z, x, y, z
        for n, bone in enumerate(self.bones):
            x, y, z = x + bone.b1x, y + bone.b1y, z + bone.b1z
            p = self.particles[n + 1]
            p.x, p.y, p.z, p.px, p.py, p.pz = x, y, z, x, y, z


class ChainKernel:
    """All chains of one sub-step rate; :meth:`step` is one loop tick.

    ``paths`` are the chains' joints (root to tip), ``colliders`` (joint, hit
    radius, offset, end) the capsules (a sphere: offset == end); ``frame_of``
    gives the frame :meth:`step` will read a joint's animated world matrix from.
    """

    def __init__(
        self,
        frame_of: Callable[[int], Frame],
        skeleton: Skeleton,
        params: Sequence[ChainParams],
        paths: Sequence[Sequence[int]],
        hits: Sequence[Sequence[int]],
        colliders: Sequence[tuple[int, float, Sequence[float], Sequence[float]]],
        substep_hz: float,
    ) -> None:
        self.h = 1.0 / substep_hz
        self.hz = substep_hz
        self.capsules = [
            Capsule(frame_of(joint), offset, end) for joint, _, offset, end in colliders
        ]
        self.chains: list[Chain] = []
        for p, path, chain_hits in zip(params, paths, hits, strict=True):
            bones = [
                Bone(skeleton, path[n], frame_of(path[n]), frame_of(path[n + 1]), length)
                for n, length in enumerate(p.lengths)
            ]
            parent = int(skeleton.parents[path[0]])
            chain = Chain(p, self.h, frame_of(parent) if parent >= 0 else Frame(), bones)
            for k in chain_hits:
                chain.contacts.append(Contact(self.capsules[k], p.radius + colliders[k][1]))
            self.chains.append(chain)
        self.started = False
        self.t_prev = 0.0
        self.t0 = 0.0
        self.done = 0
        self.steps = 0  # sub-steps run in the last tick

    def step(self, t: float, q: list[float]) -> None:
        """Advance to ``t`` on this tick's animated frames; write the chains' dofs into
        ``q`` (which holds the animated values), within their limits."""
        self._read()
        if not self.started:
            for chain in self.chains:
                chain.reset()
            self.started = True
            self.t0, self.done, self.steps = t, 0, 0
        else:
            self._advance(t)
        self.t_prev = t
        for chain in self.chains:
            _joint_values(chain, q)

    def _read(self) -> None:
        for chain in self.chains:
            f = chain.bones[0].frame
            chain.a0x, chain.a0y, chain.a0z = chain.a1x, chain.a1y, chain.a1z
            chain.a1x, chain.a1y, chain.a1z = f.tx, f.ty, f.tz
            for bone in chain.bones:
                f, c = bone.frame, bone.child
                bone.b0x, bone.b0y, bone.b0z = bone.b1x, bone.b1y, bone.b1z
                bone.b1x, bone.b1y, bone.b1z = c.tx - f.tx, c.ty - f.ty, c.tz - f.tz
        for capsule in self.capsules:
            capsule.read()

    def _advance(self, t: float) -> None:
        for chain in self.chains:  # a teleport: that chain starts over at the new pose
            dx, dy, dz = chain.a1x - chain.a0x, chain.a1y - chain.a0y, chain.a1z - chain.a0z
            if dx * dx + dy * dy + dz * dz > chain.reach2:
                chain.reset()
                chain.a0x, chain.a0y, chain.a0z = chain.a1x, chain.a1y, chain.a1z
        due = math.floor((t - self.t0) * self.hz + 1e-9)
        steps = due - self.done
        self.done = due
        span = t - self.t_prev
        self.steps = steps = min(max(steps, 0), MAX_SUBSTEPS)
        for s in range(due - steps + 1, due + 1):
            f = ((self.t0 + s * self.h) - self.t_prev) / span if span > 0 else 1.0
            f = min(max(f, 0.0), 1.0)
            for capsule in self.capsules:
                capsule.at(f)
            for chain in self.chains:
                _substep(chain, f)


def _joint_values(chain: Chain, q: list[float]) -> None:
    """Each bone's world rotation turns its animated bone onto the simulated one by the
    shortest arc; its joint's values are that rotation relative to its parent's."""
    parent = chain.parent_rot
    parent.read(chain.root_parent)
    pts, anim = chain.particles, chain.anim
    for n, bone in enumerate(chain.bones):
        a, b = pts[n], pts[n + 1]
        turn = bone.turn
        _shortest_arc(bone.b1x, bone.b1y, bone.b1z, b.x - a.x, b.y - a.y, b.z - a.z, turn)
        anim.read(bone.frame)
        _mul(turn, anim, bone.rot)
        _mul_t(parent, bone.rot, bone.local)
        _write_values(bone, q)
        parent = bone.rot


def _substep(chain: Chain, f: float) -> None:
    """Verlet with the springs and gravity, the bone lengths, the capsules, the ground."""
    pts, bones = chain.particles, chain.bones
    m = len(bones)
    for bone in bones:
        bone.bx = bone.b0x + f * (bone.b1x - bone.b0x)
        bone.by = bone.b0y + f * (bone.b1y - bone.b0y)
        bone.bz = bone.b0z + f * (bone.b1z - bone.b0z)
    if chain.follow:
        _carry(chain)
    damp, kh2, follow = chain.damp, chain.kh2, chain.follow
    for n in range(1, m + 1):
        p, up, bone = pts[n], pts[n - 1], bones[n - 1]
        # bone n − 1 pulls particle n toward x_{n−1} + its animated vector
        ex = p.x + damp * (p.x - p.px) + chain.gx + kh2 * (up.x + bone.bx - p.x)
        ey = p.y + damp * (p.y - p.py) + chain.gy + kh2 * (up.y + bone.by - p.y)
        ez = p.z + damp * (p.z - p.pz) + chain.gz + kh2 * (up.z + bone.bz - p.z)
        if n < m and not follow:  # and bone n pulls it back
            down, nb = pts[n + 1], bones[n]
            ex -= kh2 * (p.x + nb.bx - down.x)
            ey -= kh2 * (p.y + nb.by - down.y)
            ez -= kh2 * (p.z + nb.bz - down.z)
        p.ex, p.ey, p.ez = ex, ey, ez
    # the bone lengths: the predicted directions at rest length, from the new anchor
    a = pts[0]
    a.px, a.py, a.pz = a.x, a.y, a.z
    a.x = chain.a0x + f * (chain.a1x - chain.a0x)
    a.y = chain.a0y + f * (chain.a1y - chain.a0y)
    a.z = chain.a0z + f * (chain.a1z - chain.a0z)
    x, y, z = a.x, a.y, a.z  # where the bone starts
    hx, hy, hz = x, y, z  # the prediction it starts from (a follow_parent chain: x)
    for n in range(1, m + 1):
        p = pts[n]
        dx, dy, dz = p.ex - hx, p.ey - hy, p.ez - hz
        s = bones[n - 1].length / max(math.sqrt(dx * dx + dy * dy + dz * dz), _EPS)
        x, y, z = x + dx * s, y + dy * s, z + dz * s
        p.px, p.py, p.pz = p.x, p.y, p.z
        p.x, p.y, p.z = x, y, z
        if follow:  # VRM: each tail at its length from its placed head
            hx, hy, hz = x, y, z
        else:
            hx, hy, hz = p.ex, p.ey, p.ez
    if chain.contacts:
        _collide(chain)
    if chain.has_floor:
        floor = chain.floor
        for n in range(1, m + 1):
            p = pts[n]
            if p.y < floor:
                p.y = floor


def _carry(chain: Chain) -> None:
    """Turn each bone's animated vector as its simulated parent bone turned from its
    animated direction (the shortest arc), outermost first so each parent's is unturned."""
    pts, bones = chain.particles, chain.bones
    for n in range(len(bones) - 1, 0, -1):
        up, v = bones[n - 1], bones[n]
        ax, ay, az = up.bx, up.by, up.bz
        na = max(math.sqrt(ax * ax + ay * ay + az * az), _EPS)
        ax, ay, az = ax / na, ay / na, az / na
        p, c = pts[n - 1], pts[n]
        ux, uy, uz = c.x - p.x, c.y - p.y, c.z - p.z
        nu = max(math.sqrt(ux * ux + uy * uy + uz * uz), _EPS)
        ux, uy, uz = ux / nu, uy / nu, uz / nu
        kx, ky, kz = ay * uz - az * uy, az * ux - ax * uz, ax * uy - ay * ux
        cos = ax * ux + ay * uy + az * uz
        kv = kx * v.bx + ky * v.by + kz * v.bz
        w = kv / max(1.0 + cos, 1e-9)
        tx = v.bx * cos + (ky * v.bz - kz * v.by) + kx * w
        ty = v.by * cos + (kz * v.bx - kx * v.bz) + ky * w
        tz = v.bz * cos + (kx * v.by - ky * v.bx) + kz * w
        v.bx, v.by, v.bz = tx, ty, tz


def _collide(chain: Chain) -> None:
    """Push the particles out of every capsule they hit along the shortest way out, each
    push found from the positions before any of them (as the numpy path does)."""
    pts = chain.particles
    m = len(pts)
    any_hit = False
    for contact in chain.contacts:
        cap = contact.capsule
        ax, ay, az, bx, by, bz, inv = cap.ax, cap.ay, cap.az, cap.bx, cap.by, cap.bz, cap.inv
        r, r2 = contact.r, contact.r2
        for n in range(1, m):
            p = pts[n]
            px, py, pz = p.x - ax, p.y - ay, p.z - az
            t = (px * bx + py * by + pz * bz) * inv
            t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
            vx, vy, vz = px - t * bx, py - t * by, pz - t * bz
            d2 = vx * vx + vy * vy + vz * vz
            if d2 < r2:
                d = math.sqrt(d2)
                s = (r - d) / max(d, _EPS)
                p.dx += vx * s
                p.dy += vy * s
                p.dz += vz * s
                p.hit = any_hit = True
    if any_hit:
        for n in range(1, m):
            p = pts[n]
            if p.hit:
                p.x += p.dx
                p.y += p.dy
                p.z += p.dz
                p.dx, p.dy, p.dz, p.hit = 0.0, 0.0, 0.0, False


def _shortest_arc(
    ux: float, uy: float, uz: float, wx: float, wy: float, wz: float, r: Mat3
) -> None:
    """r: the rotation turning direction u onto w by the shortest arc (a half turn, which
    has no unique axis: the identity)."""
    nu = max(math.sqrt(ux * ux + uy * uy + uz * uz), _EPS)
    ux, uy, uz = ux / nu, uy / nu, uz / nu
    nw = max(math.sqrt(wx * wx + wy * wy + wz * wz), _EPS)
    wx, wy, wz = wx / nw, wy / nw, wz / nw
    c = ux * wx + uy * wy + uz * wz
    if c <= -1.0 + 1e-9:
        r.m00, r.m01, r.m02 = 1.0, 0.0, 0.0
        r.m10, r.m11, r.m12 = 0.0, 1.0, 0.0
        r.m20, r.m21, r.m22 = 0.0, 0.0, 1.0
        return
    vx, vy, vz = uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx
    k = 1.0 / (1.0 + c)
    # R = c·I + [v]× + v·vᵀ/(1 + c)
    r.m00, r.m01, r.m02 = c + vx * vx * k, -vz + vx * vy * k, vy + vx * vz * k
    r.m10, r.m11, r.m12 = vz + vy * vx * k, c + vy * vy * k, -vx + vy * vz * k
    r.m20, r.m21, r.m22 = -vy + vz * vx * k, vx + vz * vy * k, c + vz * vz * k


def _mul(a: Mat3, b: Mat3, out: Mat3) -> None:
    """out = a·b"""
    out.m00 = a.m00 * b.m00 + a.m01 * b.m10 + a.m02 * b.m20
    out.m01 = a.m00 * b.m01 + a.m01 * b.m11 + a.m02 * b.m21
    out.m02 = a.m00 * b.m02 + a.m01 * b.m12 + a.m02 * b.m22
    out.m10 = a.m10 * b.m00 + a.m11 * b.m10 + a.m12 * b.m20
    out.m11 = a.m10 * b.m01 + a.m11 * b.m11 + a.m12 * b.m21
    out.m12 = a.m10 * b.m02 + a.m11 * b.m12 + a.m12 * b.m22
    out.m20 = a.m20 * b.m00 + a.m21 * b.m10 + a.m22 * b.m20
    out.m21 = a.m20 * b.m01 + a.m21 * b.m11 + a.m22 * b.m21
    out.m22 = a.m20 * b.m02 + a.m21 * b.m12 + a.m22 * b.m22


def _mul_t(a: Mat3, b: Mat3, out: Mat3) -> None:
    """out = aᵀ·b"""
    out.m00 = a.m00 * b.m00 + a.m10 * b.m10 + a.m20 * b.m20
    out.m01 = a.m00 * b.m01 + a.m10 * b.m11 + a.m20 * b.m21
    out.m02 = a.m00 * b.m02 + a.m10 * b.m12 + a.m20 * b.m22
    out.m10 = a.m01 * b.m00 + a.m11 * b.m10 + a.m21 * b.m20
    out.m11 = a.m01 * b.m01 + a.m11 * b.m11 + a.m21 * b.m21
    out.m12 = a.m01 * b.m02 + a.m11 * b.m12 + a.m21 * b.m22
    out.m20 = a.m02 * b.m00 + a.m12 * b.m10 + a.m22 * b.m20
    out.m21 = a.m02 * b.m01 + a.m12 * b.m11 + a.m22 * b.m21
    out.m22 = a.m02 * b.m02 + a.m12 * b.m12 + a.m22 * b.m22


def _write_values(bone: Bone, q: list[float]) -> None:
    """The joint's dofs from its local rotation: a hinge's twist about its axis, a ball's
    Euler angles in its order (wrapped near the values ``q`` holds), within limits."""
    r = bone.local
    if bone.hinge:
        vx, vy, vz = r.m21 - r.m12, r.m02 - r.m20, r.m10 - r.m01
        trace = r.m00 + r.m11 + r.m22
        v = 2.0 * _ATAN2(vx * bone.hx + vy * bone.hy + vz * bone.hz, 1.0 + trace)
        q[bone.q0] = min(max(v, bone.lo0), bone.hi0)
        return
    i, j, k, s, q0 = bone.i, bone.j, bone.k, bone.sign, bone.q0
    a = _ATAN2(-s * r.at(j, k), r.at(k, k))
    q[q0] = min(max(_near(a, q[q0]), bone.lo0), bone.hi0)
    a = _ASIN(min(max(s * r.at(i, k), -1.0), 1.0))
    q[q0 + 1] = min(max(_near(a, q[q0 + 1]), bone.lo1), bone.hi1)
    a = _ATAN2(-s * r.at(i, j), r.at(i, i))
    q[q0 + 2] = min(max(_near(a, q[q0 + 2]), bone.lo2), bone.hi2)


def _near(a: float, near: float) -> float:
    """The angle a plus the whole turns that bring it nearest ``near``."""
    d = near - a
    if -math.pi <= d <= math.pi:  # no whole turn (what rounding d / 2π gives)
        return a
    return a + _TAU * round(d / _TAU)

"""Analytic two-bone IK (shoulder–elbow–wrist, hip–knee–ankle).

Two pieces: :func:`solve_two_bone`, the bare geometric solve on points (what
the benchmark times), and :class:`TwoBoneChain`, which solves a rig chain
(ball root, hinge middle) straight into joint angles. The elbow angle comes
from the exact distance equation for the rig's own offsets and hinge axis, the
root rotation from matching two frames (reach direction + bend plane), and
the bend plane from a pole direction turned by an optional swivel angle.

Reach is clamped smoothly ("soft IK"): within ``soft`` metres of full extension
the reached distance approaches the maximum exponentially, so the elbow slows
down instead of snapping straight.
"""

from __future__ import annotations

import math

from puppet.ik import rot
from puppet.ik.kin import RigKinematics
from puppet.ik.rot import Vec


def soft_reach(d: float, d_max: float, soft: float) -> float:
    """Distance actually reached for a wanted ``d``: C¹-smooth, never above ``d_max``."""
    if soft <= 0.0:
        return d if d < d_max else d_max
    start = d_max - soft
    if d <= start:
        return d
    return d_max - soft * math.exp((start - d) / soft)


def solve_two_bone(
    root: Vec, l1: float, l2: float, target: Vec, pole: Vec, soft: float = 0.0
) -> tuple[Vec, Vec]:
    """Middle and end positions of a two-bone chain reaching for ``target``.

    ``pole`` is a direction the middle joint bends towards. Unreachable targets
    are reached for along the straight line; a target on the root keeps a
    valid, folded pose.
    """
    rx, ry, rz = root
    dx = target[0] - rx
    dy = target[1] - ry
    dz = target[2] - rz
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    if d < 1e-12:
        dx, dy, dz, d = 0.0, -1e-12, 0.0, 1e-12
    ux = dx / d
    uy = dy / d
    uz = dz / d
    d_max = l1 + l2
    d_min = abs(l1 - l2)
    if soft > 0.0 and d > d_max - soft:
        d = d_max - soft * math.exp((d_max - soft - d) / soft)
    elif d > d_max:
        d = d_max
    if d < d_min:
        d = d_min
    # Law of cosines: distance along the reach line to the middle joint's foot.
    a = (d * d + l1 * l1 - l2 * l2) / (2.0 * d) if d > 0.0 else 0.0
    h2 = l1 * l1 - a * a
    h = math.sqrt(h2) if h2 > 0.0 else 0.0
    px, py, pz = pole
    pd = px * ux + py * uy + pz * uz
    vx = px - pd * ux
    vy = py - pd * uy
    vz = pz - pd * uz
    vn = math.sqrt(vx * vx + vy * vy + vz * vz)
    if vn < 1e-12:  # pole along the reach line: any perpendicular will do
        vx, vy, vz = rot.any_perpendicular((ux, uy, uz))
        vn = 1.0
    k = h / vn
    mid = (rx + ux * a + vx * k, ry + uy * a + vy * k, rz + uz * a + vz * k)
    end = (rx + ux * d, ry + uy * d, rz + uz * d)
    return mid, end


class TwoBoneChain:
    """Solves ``root`` (ball) → ``mid`` (hinge) → ``tip`` straight into joint angles."""

    def __init__(
        self,
        kin: RigKinematics,
        root: int,
        mid: int,
        tip: int,
        *,
        pole: Vec | None = None,
        soft: float = 0.0,
    ) -> None:
        self.kin = kin
        self.root, self.mid, self.tip = root, mid, tip
        self.soft = soft
        hinge = [d for d in kin.dofs[mid] if d.rotation]
        if len(hinge) != 1 or len(kin.dofs[mid]) != 1:
            raise ValueError(f"two_bone: {kin.skeleton.names[mid]!r} must be a hinge joint")
        if sum(1 for d in kin.dofs[root] if d.rotation) != 3:
            raise ValueError(f"two_bone: {kin.skeleton.names[root]!r} must be a ball joint")
        self.hinge = hinge[0]
        k = self.hinge.axis
        om = kin.offset[mid]
        ot = kin.offset[tip]
        self.om, self.ot, self.k = om, ot, k
        self.l1sq = rot.dot(om, om)
        self.l2sq = rot.dot(ot, ot)
        # |o_m + R_k(θ) o_t|² = l1² + l2² + 2(A cos θ + B sin θ + C)
        ko, kt = rot.dot(k, om), rot.dot(k, ot)
        self.A = rot.dot(om, ot) - ko * kt
        self.B = rot.dot(om, rot.cross(k, ot))
        self.C = ko * kt
        self.R = math.hypot(self.A, self.B)
        kkot = rot.scale(k, kt)  # v(θ) = o_m + k(k·o_t) + (o_t − k(k·o_t)) cos θ + (k × o_t) sin θ
        self._v_const = rot.add(om, kkot)
        self._v_cos = rot.sub(ot, kkot)
        self._v_sin = rot.cross(k, ot)
        self._perp = rot.any_perpendicular(rot.normalize(rot.add(om, ot), (1.0, 0.0, 0.0)))
        self.phi = math.atan2(self.B, self.A)  # θ of full extension
        self.d_max = math.sqrt(max(self.l1sq + self.l2sq + 2.0 * (self.R + self.C), 0.0))
        self.d_min = math.sqrt(max(self.l1sq + self.l2sq + 2.0 * (self.C - self.R), 0.0))
        lo, hi = self.hinge.lower, self.hinge.upper
        # The bend branch (θ = φ + s·acos …) whose angles lie inside the limits.
        mid_limit = 0.5 * (max(lo, -math.pi) + min(hi, math.pi))
        self.branch = 1.0 if rot.wrap_near(mid_limit, self.phi) >= self.phi else -1.0
        self.side = 0.0  # which side of the bend frame the elbow sits (sticky)
        self._f2: Vec | None = None
        self.pole = pole if pole is not None else self._natural_pole()
        self.error = 0.0

    def _natural_pole(self) -> Vec:
        """Where the elbow points when bent a little from rest, in the root parent's frame."""
        theta = self.phi + self.branch * 0.5
        v = rot.add(self.om, rot.apply(rot.axis_angle(self.k, theta), self.ot))
        e1 = rot.normalize(v)
        m_perp = rot.reject(self.om, e1)
        rest = [float(x) for x in self.kin.skeleton.rest_q]
        r_rest = self.kin.local_rotation(self.root, rest)
        return rot.normalize(rot.apply(r_rest, m_perp), (0.0, 0.0, 1.0))

    def solve(self, target: Vec, pole: Vec | None = None, swivel: float = 0.0) -> float:
        """Write the chain's dofs in ``kin.q`` to reach ``target`` (world); returns the error (m).

        ``pole``: bend direction in world space (default: the configured pole,
        which lives in the root parent's frame and so moves with the body).
        """
        kin, q = self.kin, self.kin.q
        r_pp, p_pp = kin.base(self.root)
        p_root = rot.add(p_pp, rot.apply(r_pp, kin.offset[self.root]))
        w = rot.apply_t(r_pp, rot.sub(target, p_root))  # in the root parent's frame
        d_want = rot.norm(w)
        d = soft_reach(d_want, self.d_max, self.soft)
        d = max(d, self.d_min)
        # Elbow: A cos θ + B sin θ = rhs
        h = self.hinge
        if self.R > 1e-12:
            rhs = (d * d - self.l1sq - self.l2sq) * 0.5 - self.C
            c = max(-1.0, min(1.0, rhs / self.R))
            theta = self.phi + self.branch * math.acos(c)
        else:
            theta = q[h.index]
        theta = min(max(rot.wrap_near(theta, q[h.index]), h.lower), h.upper)
        q[h.index] = theta
        # Root: the frame (reach, bend plane) at the solved elbow → the wanted one.
        # v = o_m + R_k(θ) o_t, expanded (Rodrigues) with the constant parts precomputed.
        ct, st = math.cos(theta), math.sin(theta)
        vb, vc, vs = self._v_const, self._v_cos, self._v_sin
        v = (vb[0] + vc[0] * ct + vs[0] * st, vb[1] + vc[1] * ct + vs[1] * st,
             vb[2] + vc[2] * ct + vs[2] * st)  # fmt: skip
        e1 = rot.normalize(v)
        kx, ky, kz = self.k
        ke = kx * e1[0] + ky * e1[1] + kz * e1[2]
        e3 = rot.normalize((kx - ke * e1[0], ky - ke * e1[1], kz - ke * e1[2]), self._perp)
        e2 = rot.cross(e3, e1)
        om = self.om
        m_side = om[0] * e2[0] + om[1] * e2[1] + om[2] * e2[2]
        if abs(m_side) > 1e-6 * math.sqrt(self.l1sq):
            self.side = 1.0 if m_side > 0.0 else -1.0
        elif self.side == 0.0:
            self.side = 1.0
        if d_want > 1e-12:
            f1 = (w[0] / d_want, w[1] / d_want, w[2] / d_want)
        else:  # target on the root: reach down
            f1 = rot.apply_t(r_pp, (0.0, -1.0, 0.0))
        pole_p = rot.apply_t(r_pp, pole) if pole is not None else self.pole
        p_perp = rot.reject(pole_p, f1)
        pn = rot.norm(p_perp)
        if pn > 1e-6:
            sd = self.side / pn
            f2 = (p_perp[0] * sd, p_perp[1] * sd, p_perp[2] * sd)
            if swivel != 0.0:
                f2 = rot.apply(rot.axis_angle(f1, swivel), f2)
        elif self._f2 is not None:  # pole along the reach line: keep the last bend plane
            f2 = rot.normalize(rot.reject(self._f2, f1), rot.any_perpendicular(f1))
        else:
            f2 = rot.any_perpendicular(f1)
        self._f2 = f2
        f3 = rot.cross(f1, f2)
        # F · Eᵀ = f1 e1ᵀ + f2 e2ᵀ + f3 e3ᵀ
        a0, a1, a2 = f1
        b0, b1, b2 = f2
        c0, c1, c2 = f3
        x0, x1, x2 = e1
        y0, y1, y2 = e2
        z0, z1, z2 = e3
        r_local = (
            a0 * x0 + b0 * y0 + c0 * z0, a0 * x1 + b0 * y1 + c0 * z1, a0 * x2 + b0 * y2 + c0 * z2,
            a1 * x0 + b1 * y0 + c1 * z0, a1 * x1 + b1 * y1 + c1 * z1, a1 * x2 + b1 * y2 + c1 * z2,
            a2 * x0 + b2 * y0 + c2 * z0, a2 * x1 + b2 * y1 + c2 * z1, a2 * x2 + b2 * y2 + c2 * z2,
        )  # fmt: skip
        exact = kin.set_local_rotation(self.root, r_local, q)
        kin.forget(self.root)
        # Where the tip landed (limits may have held the root): root frame · v.
        # Within limits the root's local rotation is r_local itself.
        r_root = rot.mul(r_pp, r_local) if exact else kin.compose(self.root, r_pp, p_pp, q)[0]
        kin.put(self.root, (r_root, p_root))
        reached = rot.add(p_root, rot.apply(r_root, v))
        self.error = rot.norm(rot.sub(reached, target))
        return self.error

"""Property tests of the rotation-transfer maths behind retargeting (hypothesis)."""

from __future__ import annotations

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from puppet.anim import rotbatch
from puppet.maths import rot
from puppet.rig.clipfk import ClipKinematics
from puppet.rig.fk import ForwardKinematics
from puppet.rig.pose import Pose
from puppet.rig.skeleton import JointKind, JointSpec, Skeleton
from puppet.take.retarget import Retargeter

ORDERS = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
angle = st.floats(-np.pi, np.pi, allow_nan=False)
angles3 = arrays(np.float64, (3,), elements=angle)
vec = arrays(np.float64, (3,), elements=st.floats(-1, 1, allow_nan=False)).filter(
    lambda v: np.linalg.norm(v) > 0.1
)


def unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v / np.linalg.norm(v))


def random_rotation(a: np.ndarray) -> np.ndarray:
    return rotbatch.euler_matrices(a, "zxy")


@settings(max_examples=200, deadline=None)
@given(angles3, st.sampled_from(ORDERS))
def test_euler_round_trip(a: np.ndarray, order: str) -> None:
    m = rotbatch.euler_matrices(a, order)
    ref = np.array(rot.euler_to_mat(order, tuple(a))).reshape(3, 3)
    np.testing.assert_allclose(m, ref, atol=1e-12)
    back = rotbatch.euler_angles(m, order)
    np.testing.assert_allclose(rotbatch.euler_matrices(back, order), m, atol=1e-9)
    assert -np.pi / 2 - 1e-12 <= back[1] <= np.pi / 2 + 1e-12


@settings(max_examples=100, deadline=None)
@given(st.floats(-1, 1), st.sampled_from(ORDERS), angle, angle)
def test_euler_at_gimbal_lock(sign: float, order: str, a: float, c: float) -> None:
    b = np.pi / 2 if sign >= 0 else -np.pi / 2
    m = rotbatch.euler_matrices(np.array([a, b, c]), order)
    back = rotbatch.euler_angles(m, order)
    np.testing.assert_allclose(rotbatch.euler_matrices(back, order), m, atol=1e-6)


@settings(max_examples=200, deadline=None)
@given(vec, st.floats(-3.1, 3.1), vec, st.floats(-3.1, 3.1))
def test_twist_is_the_angle_about_the_axis(
    axis: np.ndarray, t: float, other: np.ndarray, s: float
) -> None:
    u = unit(axis)
    twist = rotbatch.axis_angle(u, t)
    np.testing.assert_allclose(rotbatch.twist_angle(twist, u), t, atol=1e-9)
    # a swing about an axis perpendicular to u adds no twist
    perp = other - (other @ u) * u
    if np.linalg.norm(perp) > 1e-3:
        swing = rotbatch.axis_angle(unit(perp), s)
        assert abs(rotbatch.twist_angle(swing, u)) < 1e-9
        # swing·twist splits back into that twist
        np.testing.assert_allclose(rotbatch.twist_angle(swing @ twist, u), t, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(vec, vec)
def test_from_to_is_the_smallest_turn(u: np.ndarray, v: np.ndarray) -> None:
    a, b = unit(u), unit(v)
    r = rotbatch.from_to(a, b)
    np.testing.assert_allclose(r @ a, b, atol=1e-9)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-9)
    expected = np.arccos(np.clip(a @ b, -1, 1))
    assert abs(rotbatch.angle_of(r) - expected) < 1e-6


@settings(max_examples=100, deadline=None)
@given(angles3, arrays(np.float64, (4, 3), elements=st.floats(-1, 1, allow_nan=False)))
def test_best_rotation_recovers_a_rotation(a: np.ndarray, pts: np.ndarray) -> None:
    if np.linalg.matrix_rank(pts, tol=1e-2) < 2:
        return
    r = random_rotation(a)
    found = rotbatch.best_rotation(pts, pts @ r.T, np.ones(len(pts)))
    np.testing.assert_allclose(found, r, atol=1e-6)


def chain(order: str = "zxy", scale: float = 1.0) -> Skeleton:
    """A small humanoid: hips (free), spine, head, two legs, two arms."""

    def j(
        name: str, parent: str | None, off: tuple[float, float, float], **kw: object
    ) -> JointSpec:
        kind = JointKind.FREE if parent is None else JointKind.BALL
        return JointSpec(name, parent, tuple(scale * v for v in off), kind, order=order, **kw)  # type: ignore[arg-type]

    return Skeleton([
        j("Hips", None, (0, 1, 0)), j("Spine", "Hips", (0, 0.2, 0)), j("Head", "Spine", (0, 0.4, 0)),
        j("LeftUpperLeg", "Hips", (0.1, -0.05, 0)), j("LeftLowerLeg", "LeftUpperLeg", (0, -0.45, 0)),
        j("LeftFoot", "LeftLowerLeg", (0, -0.45, 0)),
        j("RightUpperLeg", "Hips", (-0.1, -0.05, 0)), j("RightLowerLeg", "RightUpperLeg", (0, -0.45, 0)),
        j("RightFoot", "RightLowerLeg", (0, -0.45, 0)),
        j("LeftUpperArm", "Spine", (0.2, 0.3, 0)), j("LeftLowerArm", "LeftUpperArm", (0.3, 0, 0)),
        j("LeftHand", "LeftLowerArm", (0.25, 0, 0)),
    ])  # fmt: skip


def same_up_to_a_lift(a: np.ndarray, b: np.ndarray) -> None:
    """Equal but for one vertical shift (each side's floor: the clip's lowest foot, the rest's)."""
    lift = a[..., 1] - b[..., 1]
    np.testing.assert_allclose(lift, lift.flat[0], atol=1e-9)
    np.testing.assert_allclose(a[..., [0, 2]], b[..., [0, 2]], atol=1e-9)


def poses(n: int) -> st.SearchStrategy[np.ndarray]:
    return arrays(np.float64, (2, n), elements=st.floats(-1.5, 1.5, allow_nan=False))


NAMES = {n: n for n in chain().names}


@settings(max_examples=60, deadline=None)
@given(poses(chain().n_dofs))
def test_onto_itself_is_the_identity(q: np.ndarray) -> None:
    sk = chain()
    out = Retargeter(sk, sk, NAMES, NAMES).run(q)
    rot_src, pos_src = ClipKinematics(sk).world(q)
    assert np.degrees(rotbatch.angle_of(np.swapaxes(rot_src, -1, -2) @ out.rotations)).max() < 1e-6
    same_up_to_a_lift(out.positions, pos_src)


@settings(max_examples=60, deadline=None)
@given(poses(chain().n_dofs), st.sampled_from(ORDERS), st.floats(0.3, 3.0))
def test_other_axes_and_size_keep_world_rotations(q: np.ndarray, order: str, scale: float) -> None:
    src, tgt = chain(), chain(order, scale)
    r = Retargeter(src, tgt, NAMES, NAMES)
    out = r.run(q)
    rot_src, pos_src = r.source_fk.world(q)
    err = np.degrees(rotbatch.angle_of(np.swapaxes(rot_src, -1, -2) @ out.rotations))
    assert err.max() < 1e-6
    # the solved dofs make those rotations, and the whole body is the source's, scaled
    rot_t, pos_t = r.target_fk.world(out.q)
    np.testing.assert_allclose(rot_t, out.rotations, atol=1e-9)
    same_up_to_a_lift(pos_t, pos_src * scale)


@settings(max_examples=60, deadline=None)
@given(poses(chain().n_dofs), angles3)
def test_a_rotated_rest_frame_is_aligned_away(q: np.ndarray, rest: np.ndarray) -> None:
    """A target whose arm joint frame is turned at rest (other bone axes): same world motion."""
    src = chain()
    joints = [
        dataclasses.replace(j, rest=tuple(rest)) if j.name == "LeftHand" else j for j in src.joints
    ]
    tgt = Skeleton(joints)
    out = Retargeter(src, tgt, NAMES, NAMES).run(q)
    _, pos_src = ClipKinematics(src).world(q)
    same_up_to_a_lift(out.positions, pos_src)
    # the hand turns by what the source's hand turned from its rest
    r_src, _ = ClipKinematics(src).world(q)
    r_rest_t, _ = ClipKinematics(tgt).world(tgt.rest_q[None])
    r_rest_s, _ = ClipKinematics(src).world(src.rest_q[None])
    h = tgt.index["LeftHand"]
    delta_s = r_src[:, h] @ r_rest_s[0, h].T
    delta_t = out.rotations[:, h] @ r_rest_t[0, h].T
    np.testing.assert_allclose(delta_t, delta_s, atol=1e-9)


@settings(max_examples=40, deadline=None)
@given(arrays(np.float64, (3, 19), elements=st.floats(-2, 2, allow_nan=False)))
def test_clip_fk_matches_the_tick_fk(q: np.ndarray) -> None:
    sk = Skeleton([
        JointSpec("r", None, (0, 1, 0), JointKind.FREE, order="yxz"),
        JointSpec("a", "r", (0.1, 0.2, 0), JointKind.BALL, order="xzy"),
        JointSpec("h", "a", (0, 0.3, 0), JointKind.HINGE, axis=(0.0, -1.0, 0.0)),
        JointSpec("g", "h", (0, 0.3, 0.1), JointKind.HINGE, axis=(0.3, 0.4, 0.5)),
        JointSpec("p", "g", (0, 0.1, 0), JointKind.PRISMATIC, axis=(0.0, 0.0, 1.0)),
        JointSpec("b", "p", (0.2, 0, 0), JointKind.BALL, order="zyx"),
        JointSpec("c", "b", (0.2, 0, 0), JointKind.BALL),
        JointSpec("f", "c", (0.1, 0, 0), JointKind.FIXED),
    ])  # fmt: skip
    q = q[:, : sk.n_dofs]
    rot_c, pos_c = ClipKinematics(sk).world(q)
    fk, pose = ForwardKinematics(sk), Pose(sk)
    for i in range(len(q)):
        pose.q[:] = q[i]
        fk.compute(pose)
        np.testing.assert_allclose(rot_c[i], pose.world[:, :3, :3], atol=1e-12)
        np.testing.assert_allclose(pos_c[i], pose.world[:, :3, 3], atol=1e-12)


@settings(max_examples=40, deadline=None)
@given(poses(chain().n_dofs), st.floats(-3.0, 3.0))
def test_face_forward_removes_the_starting_heading(q: np.ndarray, yaw: float) -> None:
    """A clip turned about the vertical retargets to the same rotations with face_forward."""
    src = chain("yxz")  # the root's first angle is a turn about the world vertical
    turned = q.copy()
    turned[:, src.dof_index["Hips.y"]] += yaw
    tgt = chain()
    r = Retargeter(src, tgt, NAMES, NAMES, face_forward=True)
    a, b = r.run(q), r.run(turned)
    err = np.degrees(rotbatch.angle_of(np.swapaxes(a.rotations, -1, -2) @ b.rotations))
    assert err.max() < 1e-6
    # and the first frame faces the rest's forward: the hips' heading is zero
    fwd = b.rotations[0, tgt.index["Hips"]] @ np.array([0.0, 0.0, 1.0])
    assert abs(np.arctan2(fwd[0], fwd[2])) < 1e-6

"""Retargeting between skeletons with different up axes (Y up, Z up, sideways, upside down)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_retarget import (
    A_POSE,
    BLOCKMAN_GLB,
    BLOCKMAN_VRM,
    CUSTOM_RIG,
    DEMO,
    T_POSE,
    clip,
    mapped,
    one_error_line,
    world_error_deg,
)
from test_retarget_props import NAMES, chain, poses

from puppet.anim import rotbatch
from puppet.cli import main
from puppet.config import load
from puppet.io import bvh
from puppet.rig.skeleton import Skeleton
from puppet.take.reader import read_take
from puppet.take.retarget import Retargeter, RetargetError
from puppet.take.retarget_contacts import keep_contacts
from puppet.take.upaxis import AXES, axis_name, detect_up, up_vector, world_frame, world_turn

X_90 = rotbatch.principal(0, np.pi / 2)  # Y up → Z up: y → z, z → −y (Blender's axes)


def turned(sk: Skeleton, m: np.ndarray) -> Skeleton:
    """The same skeleton with every rest offset turned by ``m`` (another world's axes)."""
    return Skeleton(
        [
            dataclasses.replace(j, offset=tuple(float(v) for v in m @ np.asarray(j.offset)))
            for j in sk.joints
        ]
    )


def turned_bvh(clip: bvh.BvhClip, m: np.ndarray) -> bvh.BvhClip:
    """The clip as an exporter with other axes writes it: offsets turned by the signed
    permutation ``m``, each channel's axis (rotation and position alike) renamed to where
    ``m`` takes it, its value negated where that axis flips."""
    axis_of = {"X": 0, "Y": 1, "Z": 2}
    joints, columns, signs = [], [], []
    col = 0
    for j in clip.joints:
        channels = []
        for c in j.channels:
            k = int(np.argmax(np.abs(m[:, axis_of[c[0]]])))
            channels.append("XYZ"[k] + c[1:])
            signs.append(float(m[k, axis_of[c[0]]]))
            columns.append(col)
            col += 1
        offset = tuple(float(v) for v in np.round(m @ np.asarray(j.offset), 9))
        joints.append(dataclasses.replace(j, offset=offset, channels=channels))
    frames = clip.frames[:, columns] * np.asarray(signs)
    return bvh.BvhClip(joints, clip.frame_time, frames)


def same_up_to_a_lift(a: np.ndarray, b: np.ndarray, up: np.ndarray, atol: float = 1e-9) -> None:
    """Equal but for one shift along ``up`` (each side's floor)."""
    lift = (a - b) @ up
    np.testing.assert_allclose(lift, lift.flat[0], atol=atol)
    flat = (a - b) - lift[..., None] * up
    np.testing.assert_allclose(flat, 0.0, atol=atol)


# --------------------------------------------------------------------------- the axes


def test_world_turns_are_the_usual_conversions() -> None:
    y, z = up_vector("y"), up_vector("z")
    np.testing.assert_array_equal(world_turn(y, z), np.round(X_90))  # Blender's Y-up import
    np.testing.assert_array_equal(world_turn(z, y), np.round(X_90).T)
    np.testing.assert_array_equal(world_turn(y, y), np.eye(3))
    for s in AXES:
        for t in AXES:
            w = world_turn(up_vector(s), up_vector(t))
            np.testing.assert_array_equal(w @ up_vector(s), up_vector(t))
            assert np.linalg.det(w) == pytest.approx(1.0)
            # a world's forward goes onto the other's: the turn is the frames' quotient
            np.testing.assert_allclose(
                w @ world_frame(up_vector(s)), world_frame(up_vector(t)), atol=1e-12
            )


def test_auto_detection_finds_y_for_the_test_skeletons_and_z_turned() -> None:
    character = load(BLOCKMAN_GLB.parent.parent / "character.toml").skeleton()
    from puppet.config.loader import from_dict

    vrm = from_dict({"rig": {"file": str(BLOCKMAN_VRM)}}, BLOCKMAN_VRM.with_suffix(".toml"))
    skeletons = [clip(T_POSE)[0], clip(A_POSE)[0], load(DEMO).skeleton(), character]
    skeletons.append(vrm.skeleton())
    for sk in skeletons:
        r = Retargeter(sk, turned(sk, X_90), mapped(sk), mapped(sk))
        assert axis_name(r.source_up) == "y" and axis_name(r.target_up) == "z", sk.names[0]
        assert not r.notes
    sk = chain()
    assert axis_name(Retargeter(sk, sk, NAMES, NAMES).source_up) == "y"


def test_auto_detection_falls_back_to_y_with_a_note() -> None:
    sk = chain()
    arm = {b: b for b in ("LeftUpperArm", "LeftLowerArm", "LeftHand")}
    r = Retargeter(turned(sk, X_90), sk, arm, arm)
    assert axis_name(r.source_up) == "y" and axis_name(r.target_up) == "y"
    notes = r.run(sk.rest_q[None]).notes
    assert any("source up axis not detected" in n and "source_up" in n for n in notes)
    assert any("target up axis not detected" in n for n in notes)
    # a body lying diagonally cannot be told either
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.1]])
    up, why = detect_up(pos, {"Hips": 0, "Head": 1})
    assert axis_name(up) == "y" and "leans" in why


# --------------------------------------------------------------------------- the transfer


@settings(max_examples=40, deadline=None)
@given(poses(chain().n_dofs), st.sampled_from(sorted(AXES)))
def test_onto_a_skeleton_in_another_world_and_back(q: np.ndarray, up: str) -> None:
    """Y up → the same skeleton standing along ``up`` (auto-detected) → Y up again."""
    a = chain()
    b = turned(a, world_frame(up_vector(up)))
    there = Retargeter(a, b, NAMES, NAMES)
    assert axis_name(there.target_up) == up
    w = there.world_turn
    out = there.run(q)
    rot_a, pos_a = there.source_fk.world(q)
    # every world delta is the source's after the axis change: W·S·Wᵀ (rest rotations are I)
    assert world_error_deg(w @ rot_a @ w.T, out.rotations).max() < 1e-6
    rot_b, pos_b = there.target_fk.world(out.q)
    assert world_error_deg(rot_b, out.rotations).max() < 1e-6
    same_up_to_a_lift(pos_b, pos_a @ w.T, there.target_up)
    back_r = Retargeter(b, a, NAMES, NAMES)
    back = back_r.run(out.q)
    assert world_error_deg(rot_a, back.rotations).max() < 1e-6
    same_up_to_a_lift(back.positions, pos_a, back_r.target_up)


def test_a_mocap_clip_onto_a_z_up_copy_and_back() -> None:
    """The Mixamo T-pose clip → its skeleton turned +90° about x (Z up) → back."""
    a, qa, _ = clip(T_POSE)
    b = turned(a, X_90)
    ma = mapped(a)
    there = Retargeter(a, b, ma, ma)
    assert axis_name(there.source_up) == "y" and axis_name(there.target_up) == "z"
    assert there.height_ratio == pytest.approx(1.0)
    out = there.run(qa)
    rot_a, pos_a = there.source_fk.world(qa)
    w = there.world_turn
    for p in there.pairs:
        err = world_error_deg(w @ rot_a[:, p.source] @ w.T, out.rotations[:, p.target])
        assert err.max() < 1e-6, p.bone
    # the hips travel the source's way, turned: forward along −y, up along z
    hips = there.by_bone["Hips"]
    travel_a = pos_a[:, hips.source] - pos_a[0, hips.source]
    travel_b = out.positions[:, hips.target] - out.positions[0, hips.target]
    np.testing.assert_allclose(travel_b, travel_a @ w.T, atol=1e-9)
    back_r = Retargeter(b, a, ma, ma)
    back = back_r.run(out.q)
    for p in back_r.pairs:
        err = world_error_deg(rot_a[:, p.target], back.rotations[:, p.target])
        assert err.max() < 1e-6, p.bone
    solved, _ = back_r.target_fk.world(back.q)
    assert world_error_deg(solved, back.rotations).max() < 1e-6


def test_root_travel_scales_with_hip_height_along_each_up() -> None:
    """A Z-up source twice the size onto a Y-up target: the ratio is the heights along each up."""
    src, q, _ = clip(A_POSE)
    big_z = turned(src, 2.0 * X_90)
    r = Retargeter(big_z, src, mapped(src), mapped(src))
    assert r.height_ratio == pytest.approx(0.5)
    q_z = Retargeter(src, big_z, mapped(src), mapped(src)).run(q).q
    out = r.run(q_z)
    _, s_pos = r.source_fk.world(q_z)
    hips = r.by_bone["Hips"]
    travel_s = (s_pos[:, hips.source] - s_pos[0, hips.source]) @ r.world_turn.T
    travel_t = out.positions[:, hips.target] - out.positions[0, hips.target]
    np.testing.assert_allclose(travel_t, 0.5 * travel_s, atol=1e-9)


def test_named_up_axes_override_detection() -> None:
    a, qa, _ = clip(A_POSE)
    b = turned(a, X_90)
    m = mapped(a)
    auto = Retargeter(b, a, m, m).run(qa[:20])
    named = Retargeter(b, a, m, m, source_up="z", target_up="y").run(qa[:20])
    np.testing.assert_array_equal(auto.q, named.q)
    # taken as Y up, the Z-up source lies on its back: the target follows it there
    wrong = Retargeter(b, a, m, m, source_up="y", target_up="y")
    hips = wrong.by_bone["Hips"].target
    assert (
        world_error_deg(auto.rotations[:, hips], wrong.run(qa[:20]).rotations[:, hips]).min() > 45
    )
    with pytest.raises(RetargetError, match="source_up: expected one of auto, y, z"):
        Retargeter(b, a, m, m, source_up="up")


@settings(max_examples=30, deadline=None)
@given(poses(chain().n_dofs), st.floats(-3.0, 3.0))
def test_face_forward_turns_about_the_source_up(q: np.ndarray, yaw: float) -> None:
    """A Z-up clip turned about z retargets onto a Y-up rig alike with face_forward."""
    src = turned(chain("zxy"), X_90)  # the root's first angle turns about the world's z: up
    turned_clip = q.copy()
    turned_clip[:, src.dof_index["Hips.z"]] += yaw
    tgt = chain()
    r = Retargeter(src, tgt, NAMES, NAMES, face_forward=True)
    a, b = r.run(q), r.run(turned_clip)
    assert world_error_deg(a.rotations, b.rotations).max() < 1e-6
    fwd = b.rotations[0, tgt.index["Hips"]] @ np.array([0.0, 0.0, 1.0])
    assert abs(np.arctan2(fwd[0], fwd[2])) < 1e-6


def test_contacts_of_a_z_up_source_are_the_y_up_ones() -> None:
    src, q, times = clip(T_POSE)
    z_src = turned(src, X_90)
    m = mapped(src)
    q_z = Retargeter(src, z_src, m, m).run(q).q
    tgt = load(BLOCKMAN_GLB.parent.parent / "character.toml").skeleton()
    mt = mapped(tgt)
    r_y, r_z = Retargeter(src, tgt, m, mt), Retargeter(z_src, tgt, m, mt)
    kept_y, summary_y = keep_contacts(r_y, r_y.run(q), q, times)
    kept_z, summary_z = keep_contacts(r_z, r_z.run(q_z), q_z, times)
    assert summary_y["spans"] >= 2 and summary_z == summary_y
    np.testing.assert_allclose(kept_z, kept_y, atol=1e-6)


# --------------------------------------------------------------------------- the CLI


def z_up_clip(tmp_path: Path) -> Path:
    path = tmp_path / "walk-zup.bvh"
    bvh.write_bvh(turned_bvh(bvh.read_bvh(T_POSE), np.round(X_90)), path)
    return path


def test_cli_a_z_up_export_gives_the_y_up_take(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    z_bvh = z_up_clip(tmp_path)
    y_out, z_out = tmp_path / "y.mcap", tmp_path / "z.mcap"
    assert main(["take", "retarget", str(T_POSE), "--to", str(BLOCKMAN_VRM), str(y_out)]) == 0
    assert main(["take", "retarget", str(z_bvh), "--to", str(BLOCKMAN_VRM), str(z_out)]) == 0
    assert "the clip's z onto the rig's y" in capsys.readouterr().out
    y_take, z_take = read_take(y_out), read_take(z_out)
    summary = z_take.header["extra"]["retarget"]
    assert summary["source_up"] == "z" and summary["target_up"] == "y"
    np.testing.assert_allclose(z_take.q, y_take.q, atol=1e-5)
    # named on the command line: the same; named wrong: another take
    args = ["take", "retarget", str(z_bvh), "--to", str(BLOCKMAN_VRM), "--json"]
    named, wrong = tmp_path / "named.mcap", tmp_path / "wrong.mcap"
    assert main([*args, "--source-up", "z", str(named)]) == 0
    assert json.loads(capsys.readouterr().out)["source_up"] == "z"
    np.testing.assert_allclose(read_take(named).q, y_take.q, atol=1e-5)
    assert main([*args, "--source-up", "y", str(wrong)]) == 0
    capsys.readouterr()
    assert np.abs(read_take(wrong).q - y_take.q).max() > 0.5


def test_the_config_names_the_up_axes(tmp_path: Path) -> None:
    cfg = tmp_path / "hero.toml"
    cfg.write_text(
        f'[rig]\nfile = "{BLOCKMAN_VRM.as_posix()}"\n\n[retarget]\nsource_up = "y"\ntarget_up = "y"\n'
    )
    out = tmp_path / "o.mcap"
    assert main(["take", "retarget", str(z_up_clip(tmp_path)), "--to", str(cfg), str(out)]) == 0
    assert read_take(out).header["extra"]["retarget"]["source_up"] == "y"


@pytest.mark.parametrize(
    ("table", "words"),
    [
        (
            '[retarget]\nsource_up = "up"\n',
            ["crane.toml: retarget.source_up", "an up axis", "'up'"],
        ),
        ('[retarget]\ntarget_up = "+z"\n', ["retarget.target_up", "one of auto, y, z", "'z'"]),
        ("[retarget]\nsource_up = 1\n", ["retarget.source_up"]),
    ],
)
def test_bad_up_axes_in_the_config_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, words: list[str]
) -> None:
    cfg = tmp_path / "crane.toml"
    cfg.write_text(CUSTOM_RIG + "\n" + table)
    assert main(["take", "retarget", str(A_POSE), "--to", str(cfg), str(tmp_path / "o.mcap")]) == 2
    err = one_error_line(capsys)
    for w in words:
        assert w in err


def test_bad_up_axes_on_the_command_line_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o.mcap"
    args = ["take", "retarget", str(A_POSE), "--to", str(DEMO), "--source-up", "zz", str(out)]
    assert main(args) == 2
    err = one_error_line(capsys)
    assert "--source-up" in err and "one of auto, y, z" in err and "'zz'" in err
    assert not out.exists()
    play = ["play", str(A_POSE), "--retarget", str(DEMO), "--target-up", "w", "--headless"]
    assert main(play) == 2
    assert "--target-up" in one_error_line(capsys)

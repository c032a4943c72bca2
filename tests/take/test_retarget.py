"""Retargeting: round trips, rest-pose alignment, contacts, the CLI and its bad input."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from puppet.anim import rotbatch
from puppet.cli import main
from puppet.config import load
from puppet.io import bvh
from puppet.rig.skeleton import JointKind, Skeleton
from puppet.take.bonemaps import detect_preset, preset_map
from puppet.take.reader import read_take
from puppet.take.retarget import Retargeter
from puppet.take.retarget_contacts import contact_mask, keep_contacts, spans

ROOT = Path(__file__).resolve().parents[2]
BVH = ROOT / "puppet" / "data" / "bvh"
T_POSE = BVH / "freebvh-sample.bvh"  # Mixamo names, T-pose, Z-Y-X channels
A_POSE = BVH / "mocapbank-sample.bvh"  # Biovision names, arms down, Z-X-Y channels
DEMO = ROOT / "configs" / "demo.toml"
BLOCKMAN_VRM = ROOT / "configs" / "characters" / "blockman.vrm"
BLOCKMAN_GLB = ROOT / "configs" / "characters" / "blockman.glb"


def clip(path: Path) -> tuple[Skeleton, np.ndarray, np.ndarray]:
    return bvh.clip_to_rig(bvh.read_bvh(path), 0.01)


def mapped(sk: Skeleton) -> dict[str, str]:
    return detect_preset(sk.names)[1]


def rearranged(sk: Skeleton) -> Skeleton:
    """The same shape with other joint axes: every ball in XYZ order, rotated rest frames."""
    joints = []
    for j in sk.joints:
        if j.kind in (JointKind.BALL, JointKind.FREE):
            n = len(j.dofs())
            rest = (0.0,) * (n - 3) + (0.3, -0.2, 0.1) if j.parent is not None else ()
            j = dataclasses.replace(j, order="xyz", rest=rest)
        joints.append(j)
    return Skeleton(joints)


def scaled(v: tuple[float, float, float], s: float) -> tuple[float, float, float]:
    return (v[0] * s, v[1] * s, v[2] * s)


def world_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.asarray(np.degrees(rotbatch.angle_of(np.swapaxes(a, -1, -2) @ b)))


def bone_directions(pos: np.ndarray, parent: int, child: int) -> np.ndarray:
    d = pos[:, child] - pos[:, parent]
    return np.asarray(d / np.linalg.norm(d, axis=-1, keepdims=True))


def test_presets_are_detected() -> None:
    assert detect_preset(clip(T_POSE)[0].names)[0] == "mixamo"  # "mixamorig:" prefixes
    assert detect_preset(clip(A_POSE)[0].names)[0] == "biovision"
    assert detect_preset(load(DEMO).skeleton().names)[0] == "puppet"
    assert preset_map(["mixamorig:LeftForeArm"], "mixamo") == {
        "LeftLowerArm": "mixamorig:LeftForeArm"
    }


def test_a_to_b_to_a_keeps_the_mapped_rotations() -> None:
    """Mixamo T-pose clip → Biovision A-pose rig with other axes and rest frames → back."""
    a, qa, _ = clip(T_POSE)
    b = rearranged(clip(A_POSE)[0])
    ma, mb = mapped(a), mapped(b)
    there = Retargeter(a, b, ma, mb).run(qa)
    back_r = Retargeter(b, a, mb, ma)
    back = back_r.run(there.q)
    rot_a, _ = back_r.target_fk.world(qa)
    assert len(back_r.pairs) >= 17
    for p in back_r.pairs:
        err = world_error_deg(rot_a[:, p.target], back.rotations[:, p.target])
        assert err.max() < 1e-6, p.bone
    # and the joint values themselves drive the same rotations (not only the solver's view)
    solved, _ = back_r.target_fk.world(back.q)
    assert world_error_deg(solved, back.rotations).max() < 1e-6


def test_demo_rig_to_a_vrm_and_back_gives_its_joint_values() -> None:
    """Demo rig (hinges, limits, its own names) → blockman.vrm (VRM humanoid map) → demo."""
    from puppet.config.loader import from_dict
    from puppet.take.bonemaps import from_vrm

    a, qa, _ = clip(A_POSE)
    demo = load(DEMO).skeleton()
    md = mapped(demo)
    q_demo = Retargeter(a, demo, mapped(a), md).run(qa).q  # a take the demo rig can play
    vrm = from_dict({"rig": {"file": str(BLOCKMAN_VRM)}}, BLOCKMAN_VRM.with_suffix(".toml"))
    mv = from_vrm(vrm.sections["character"].humanoid)
    there = Retargeter(demo, vrm.skeleton(), md, mv).run(q_demo)
    back = Retargeter(vrm.skeleton(), demo, mv, md).run(there.q)
    assert back.clamped == 0
    np.testing.assert_allclose(back.q, q_demo, atol=1e-9)


def test_round_trip_through_a_rig_with_limits_and_hinges_is_within_them() -> None:
    """Onto the demo rig (hinge elbows and knees, limits) and back: close where the rig can follow."""
    a, qa, _ = clip(A_POSE)
    demo = load(DEMO).skeleton()
    ma, md = mapped(a), mapped(demo)
    there = Retargeter(a, demo, ma, md).run(qa)
    assert np.all(there.q >= demo.lower - 1e-9) and np.all(there.q <= demo.upper + 1e-9)
    back_r = Retargeter(demo, a, md, ma)
    back = back_r.run(there.q)
    rot_a, _ = back_r.target_fk.world(qa)
    # the head's world orientation is a composite of limited joints: it follows, roughly
    head = back_r.by_bone["Head"].target
    assert np.median(world_error_deg(rot_a[:, head], back.rotations[:, head])) < 30.0


def test_t_pose_source_on_an_a_pose_target_points_the_bones_alike() -> None:
    src, q, _ = clip(T_POSE)
    tgt = clip(A_POSE)[0]
    r = Retargeter(src, tgt, mapped(src), mapped(tgt))
    out = r.run(np.vstack([src.rest_q, q]))
    _, s_pos = r.source_fk.world(np.vstack([src.rest_q, q]))
    limbs = [("LeftUpperArm", "LeftLowerArm"), ("RightLowerArm", "RightHand"),
             ("LeftUpperLeg", "LeftLowerLeg"), ("Spine", "Chest"), ("Neck", "Head")]  # fmt: skip
    by = r.by_bone
    for parent, child in limbs:
        ds = bone_directions(s_pos, by[parent].source, by[child].source)
        dt = bone_directions(out.positions, by[parent].target, by[child].target)
        assert np.degrees(np.arccos(np.clip(np.sum(ds * dt, -1), -1, 1))).max() < 1e-4
    # the source's rest (T-pose) lifts the target's hanging arm out to the side
    upper, lower = by["LeftUpperArm"].target, by["LeftLowerArm"].target
    rest_dir = bone_directions(r.target_rest[1][None], upper, lower)[0]
    lifted = bone_directions(out.positions[:1], upper, lower)[0]
    assert rest_dir[1] < -0.8 and abs(lifted[1]) < 0.1 and lifted[0] > 0.9


def test_root_translation_scales_with_hip_height() -> None:
    src, q, _ = clip(A_POSE)
    joints = [dataclasses.replace(j, offset=scaled(j.offset, 2.0)) for j in src.joints]
    big = Skeleton(joints)
    r = Retargeter(src, big, mapped(src), mapped(big))
    assert r.height_ratio == pytest.approx(2.0)
    out = r.run(q)
    _, s_pos = r.source_fk.world(q)
    hips = r.by_bone["Hips"]
    travel_s = s_pos[:, hips.source] - s_pos[0, hips.source]
    travel_t = out.positions[:, hips.target] - out.positions[0, hips.target]
    np.testing.assert_allclose(travel_t, 2.0 * travel_s, atol=1e-9)


def long_legged(sk: Skeleton, thigh: float, shin: float) -> Skeleton:
    """Other leg proportions: planted feet slide unless contacts are kept."""
    scale = {"LeftLeg": thigh, "RightLeg": thigh, "LeftFoot": shin, "RightFoot": shin}
    joints = [
        dataclasses.replace(j, offset=scaled(j.offset, scale.get(j.name, 1.0))) for j in sk.joints
    ]
    return Skeleton(joints)


def foot_slide(pos: np.ndarray, joint: int, mask: np.ndarray) -> float:
    """The largest distance of the foot from where it stands, over the contact spans (m)."""
    worst = 0.0
    for a, b in spans(mask):
        p = pos[a : b + 1, joint]
        worst = max(worst, float(np.max(np.linalg.norm(p - p.mean(axis=0), axis=1))))
    return worst


def test_kept_contacts_do_not_slide_where_the_source_did_not() -> None:
    src, q, times = clip(T_POSE)
    base = load(BLOCKMAN_GLB.parent.parent / "character.toml").skeleton()
    tgt = long_legged(base, 1.35, 0.75)
    r = Retargeter(src, tgt, mapped(src), mapped(tgt))
    plain = r.run(q)
    q_kept, summary = keep_contacts(r, plain, q, times)
    assert summary["spans"] >= 2 and "LeftFoot" in summary["effectors"]
    _, s_pos = r.source_fk.world(q)
    _, kept_pos = r.target_fk.world(q_kept)
    scale = 0.9
    for foot in ("LeftFoot", "RightFoot"):
        p = r.by_bone[foot]
        floor = float(np.min(s_pos[:, p.source, 1]))
        mask = contact_mask(s_pos[:, p.source], times, floor, scale)
        if not mask.any():
            continue
        source_slide = foot_slide(s_pos, p.source, mask)
        kept = foot_slide(kept_pos, p.target, mask)
        loose = foot_slide(plain.positions, p.target, mask)
        assert kept < 0.003 + 0.1 * source_slide, foot
        assert kept < loose, foot  # the check can fail: without IK the feet move
    # the rest of the body is left as retargeted
    spine = r.by_bone["Spine"].target
    np.testing.assert_allclose(kept_pos[:, spine], plain.positions[:, spine], atol=1e-9)


# --------------------------------------------------------------------------- CLI


def test_cli_retargets_a_bvh_onto_the_demo_rig(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo.mcap"
    assert main(["take", "retarget", str(A_POSE), "--to", str(DEMO), str(out)]) == 0
    assert "19 bones" in capsys.readouterr().out
    take = read_take(out)
    demo = load(DEMO).skeleton()
    assert take.dofs == list(demo.dof_names)
    assert len(take.times) == 455
    assert take.header["extra"]["retarget"]["bones"][0] == "Hips"
    assert main(["play", str(out), "--headless", "--duration", "0.2"]) == 0  # its config: demo


def test_play_retargets_on_the_fly(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    imported = tmp_path / "walk.mcap"
    assert main(["take", "import", str(T_POSE), str(imported)]) == 0
    capsys.readouterr()
    # as before: a take of another skeleton does not play on the demo rig, with a hint
    assert main(["play", str(imported), "--config", str(DEMO), "--headless"]) == 1
    assert "--retarget" in capsys.readouterr().err
    args = ["play", str(imported), "--retarget", str(DEMO), "--headless", "--duration", "0.2"]
    assert main(args) == 0
    args = ["play", str(T_POSE), "--retarget", str(BLOCKMAN_VRM), "--headless", "--duration", "0.2"]
    assert main(args) == 0


def test_cli_keep_contacts_onto_a_vrm(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bm.mcap"
    args = ["take", "retarget", str(T_POSE), "--to", str(BLOCKMAN_VRM), "--keep-contacts"]
    assert main([*args, "--json", str(out)]) == 0
    assert '"contacts"' in capsys.readouterr().out
    assert read_take(out).header["extra"]["retarget"]["contacts"]["spans"] >= 2


def one_error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


CUSTOM_RIG = """
[rig]
name = "crane"

[[rig.joints]]
name = "base"
kind = "ball"
offset = [0.0, 1.0, 0.0]

[[rig.joints]]
name = "boom"
parent = "base"
kind = "ball"
offset = [0.0, 0.5, 0.0]
"""


def test_a_rig_without_a_bone_map_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "crane.toml"
    cfg.write_text(CUSTOM_RIG)
    out = tmp_path / "o.mcap"
    assert main(["take", "retarget", str(A_POSE), "--to", str(cfg), str(out)]) == 2
    err = one_error_line(capsys)
    assert "retarget.target" in err and "[retarget.target]" in err
    assert not out.exists()
    # a character file with no humanoid map whose joints match no preset
    urdf = ROOT / "tests" / "data" / "characters" / "nodder.urdf"
    assert main(["take", "retarget", str(A_POSE), "--to", str(urdf), str(out)]) == 2
    assert "humanoid bone map" in one_error_line(capsys)


def test_a_clip_without_frames_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    head = T_POSE.read_text().split("MOTION")[0]
    empty = tmp_path / "empty.bvh"
    empty.write_text(head + "MOTION\nFrames: 0\nFrame Time: 0.0333\n")
    out = tmp_path / "o.mcap"
    assert main(["take", "retarget", str(empty), "--to", str(DEMO), str(out)]) == 2
    assert "no frames" in one_error_line(capsys)
    src = clip(T_POSE)[0]
    r = Retargeter(src, src, mapped(src), mapped(src))
    assert r.run(np.zeros((0, src.n_dofs))).q.shape == (0, src.n_dofs)


def test_an_explicit_table_maps_a_custom_rig(tmp_path: Path) -> None:
    cfg = tmp_path / "crane.toml"
    cfg.write_text(CUSTOM_RIG + '\n[retarget.target]\nHips = "base"\nSpine = "boom"\n')
    out = tmp_path / "o.mcap"
    assert main(["take", "retarget", str(A_POSE), "--to", str(cfg), str(out)]) == 0
    assert read_take(out).header["extra"]["retarget"]["bones"] == ["Hips", "Spine"]


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ('[retarget.target]\nHipz = "base"\n', ["retarget.target.Hipz", "did you mean 'Hips'"]),
        ('[retarget.target]\nHips = "bsae"\n', ["retarget.target.Hips", "a joint of the rig"]),
        ('[retarget.source]\nHips = "pelvis"\n', ["retarget.source.Hips", "mocapbank"]),
        ('[retarget]\nsource_preset = "mixamoo"\n', ["retarget.source_preset", "mixamo"]),
    ],
)
def test_bad_retarget_tables_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], table: str, words: list[str]
) -> None:
    cfg = tmp_path / "crane.toml"
    cfg.write_text(CUSTOM_RIG + "\n" + table)
    assert main(["take", "retarget", str(A_POSE), "--to", str(cfg), str(tmp_path / "o.mcap")]) == 2
    err = one_error_line(capsys)
    for w in words:
        assert w in err


def test_the_benchmark_suite_reports_its_figure() -> None:
    from puppet import registry

    result = registry.load("bench", "retarget")(quick=True)
    assert result["retarget_bones"] == 60 and result["retarget_mapped_bones"] >= 50
    assert result["retarget_frames_per_s"] > 0  # the target (10,000) is the bench's, not a test's
    assert result["retarget_target_frames_per_s"] == 10_000


def test_the_config_section_turns_contacts_on(tmp_path: Path) -> None:
    cfg = tmp_path / "hero.toml"
    cfg.write_text(
        f'[rig]\nfile = "{BLOCKMAN_VRM.as_posix()}"\n\n'
        '[retarget]\nkeep_contacts = true\nsource_preset = "mixamo"\n'
    )
    out = tmp_path / "o.mcap"
    assert main(["take", "retarget", str(T_POSE), "--to", str(cfg), str(out)]) == 0
    summary = read_take(out).header["extra"]["retarget"]
    assert summary["contacts"]["spans"] >= 2 and len(summary["bones"]) == 22

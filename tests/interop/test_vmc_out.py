"""VMC out as receivers read it: Unity bone names, Hips, root, Unity's frame, blends, bundles."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from vmc_helpers import decode, demo_frame, demo_parents, matrix, pose, receiver_world

from puppet.clock import MONOTONIC
from puppet.humanoid import HUMAN_BONES
from puppet.outputs.vmc import VmcOptions, VmcOutput, parse_endpoint
from puppet.types import Health
from tests.configs import error_of

DEMO_BONES = {
    "Hips", "Spine", "Chest", "Neck", "Head", "Jaw",
    "LeftShoulder", "LeftUpperArm", "LeftLowerArm", "LeftHand",
    "RightShoulder", "RightUpperArm", "RightLowerArm", "RightHand",
    "LeftUpperLeg", "LeftLowerLeg", "LeftFoot", "RightUpperLeg", "RightLowerLeg", "RightFoot",
}  # fmt: skip


def frame_messages(values: dict[str, float], **options: object) -> list[tuple[str, list]]:
    pipe, frame = demo_frame(**options)
    pose(pipe, values)
    return [m for d in frame.datagrams(pipe.tick) for m in decode(d)]


def test_the_demo_sends_every_bone_by_its_unity_name_hips_included() -> None:
    msgs = frame_messages({})
    bones = [a[0] for addr, a in msgs if addr == "/VMC/Ext/Bone/Pos"]
    assert set(bones) == DEMO_BONES and len(bones) == len(DEMO_BONES)
    assert all(b in HUMAN_BONES for b in bones)
    roots = [a for addr, a in msgs if addr == "/VMC/Ext/Root/Pos"]
    assert len(roots) == 1 and roots[0][0] == "root"
    assert np.allclose(roots[0][1:], [0, 0, 0, 0, 0, 0, 1])  # the model root at the origin
    hips = next(a for addr, a in msgs if addr == "/VMC/Ext/Bone/Pos" and a[0] == "Hips")
    assert np.allclose(hips[1:4], [0.0, 1.0, 0.0])  # the hips 1 m above the root, not the root
    assert msgs[0] == ("/VMC/Ext/OK", [1, 3, 0, 1])
    assert msgs[1][0] == "/VMC/Ext/T"


def test_the_rigs_left_arm_raised_raises_the_avatars_left_arm() -> None:
    # shoulder_l.z +80°: the rig's left arm (+X) swings up toward +Y
    msgs = frame_messages({"shoulder_l.z": 80.0})
    world = receiver_world(msgs, demo_parents())
    # Unity's avatar has its left arm along −X in the T-pose
    arm = world["LeftUpperArm"][:3, :3] @ np.array([-1.0, 0.0, 0.0])
    assert np.allclose(arm, [-np.cos(np.radians(80)), np.sin(np.radians(80)), 0.0], atol=1e-6)
    right = world["RightUpperArm"][:3, :3] @ np.array([1.0, 0.0, 0.0])
    assert np.allclose(right, [1.0, 0.0, 0.0], atol=1e-6)  # the other arm stays down… out
    bones = {a[0]: a[1:] for addr, a in msgs if addr == "/VMC/Ext/Bone/Pos"}
    assert not np.allclose(bones["LeftUpperArm"][3:], [0, 0, 0, 1])
    assert np.allclose(bones["RightUpperArm"][3:], [0, 0, 0, 1], atol=1e-7)
    # the left hand ends up above the left shoulder, on the avatar's left (−X)
    hand, shoulder = world["LeftHand"][:3, 3], world["LeftUpperArm"][:3, 3]
    assert hand[1] > shoulder[1] + 0.4 and hand[0] < 0


_DOFS = ("chest.x", "chest.z", "neck.x", "head.y", "shoulder_l.x", "shoulder_l.y",
         "shoulder_l.z", "elbow_l", "wrist_r.z", "hip_l.x", "knee_r", "pelvis.y", "jaw")  # fmt: skip


@settings(max_examples=25)
@given(st.lists(st.floats(-60, 60), min_size=len(_DOFS), max_size=len(_DOFS)))
def test_the_receiver_composes_the_rigs_pose_mirrored(angles: list[float]) -> None:
    pipe, frame = demo_frame()
    pose(pipe, dict(zip(_DOFS, angles)))
    msgs = [m for d in frame.datagrams(pipe.tick) for m in decode(d)]
    world = receiver_world(msgs, demo_parents())
    mirror = np.diag([-1.0, 1.0, 1.0])
    for bone, joint in (("LeftHand", "wrist_l"), ("Head", "head"), ("RightFoot", "ankle_r")):
        rig = pipe.pose.world[pipe.skeleton.index[joint]]
        assert np.allclose(world[bone][:3, 3], mirror @ rig[:3, 3], atol=1e-5)
        assert np.allclose(world[bone][:3, :3], mirror @ rig[:3, :3] @ mirror, atol=1e-5)


def test_the_jaw_opens_the_mouth_expression_once_per_frame() -> None:
    msgs = frame_messages({"jaw": 12.5})
    vals = [a for addr, a in msgs if addr == "/VMC/Ext/Blend/Val"]
    assert vals == [["A", 0.5]]
    addresses = [addr for addr, _ in msgs]
    assert addresses.count("/VMC/Ext/Blend/Apply") == 1 and addresses[-1] == "/VMC/Ext/Blend/Apply"
    assert [a for addr, a in frame_messages({"jaw": 25.0}, vrm="1") if "Val" in addr] == [
        ["aa", 1.0]
    ]


def test_a_blend_map_reads_channels_and_dofs() -> None:
    msgs = frame_messages({"jaw": 25.0}, blend_map={"Blink": "sig/talk", "O": "jaw"})
    vals = {a[0]: a[1] for addr, a in msgs if addr == "/VMC/Ext/Blend/Val"}
    assert vals == {"Blink": 0.0, "O": 1.0}  # no channel yet: 0


def test_without_positions_only_the_hips_carry_one() -> None:
    msgs = frame_messages({}, send_positions=False)
    bones = {a[0]: a[1:4] for addr, a in msgs if addr == "/VMC/Ext/Bone/Pos"}
    assert np.allclose(bones.pop("Hips"), [0, 1, 0])
    assert all(np.allclose(p, 0) for p in bones.values())


def test_bundles_stay_within_the_datagram_limit_in_order() -> None:
    whole = frame_messages({"jaw": 5.0}, max_datagram=65000)
    pipe, frame = demo_frame(max_datagram=400)
    pose(pipe, {"jaw": 5.0})
    dgrams = frame.datagrams(pipe.tick)
    assert len(dgrams) > 2 and all(len(d) <= 400 for d in dgrams)
    split = [m for d in dgrams for m in decode(d)]
    assert [a for a, _ in split] == [a for a, _ in whole]


def test_root_scale_and_offset_go_as_v2_1() -> None:
    msgs = frame_messages({}, root_scale=(1.0, 1.0, 1.0), root_offset=(0.0, 0.1, 0.0))
    root = next(a for addr, a in msgs if addr == "/VMC/Ext/Root/Pos")
    assert len(root) == 14 and np.allclose(root[8:], [1, 1, 1, 0, 0.1, 0])


def test_endpoints_parse() -> None:
    assert parse_endpoint("10.0.0.2:39540") == ("10.0.0.2", 39540)
    assert parse_endpoint("[::1]:9000") == ("::1", 9000)
    assert parse_endpoint("localhost") == ("localhost", 39539)


def _receiver() -> tuple[socket.socket, int]:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(5.0)
    return s, s.getsockname()[1]


def test_streams_every_frame_to_several_destinations() -> None:
    (a, pa), (b, pb) = _receiver(), _receiver()
    pipe, _ = demo_frame()
    out = VmcOutput("v", VmcOptions(destinations=(f"127.0.0.1:{pa}", f"127.0.0.1:{pb}")), MONOTONIC)

    class Ctx:
        skeleton = pipe.skeleton
        target_names = pipe.mapping.names
        channel_names = staticmethod(tuple)

    out.start(Ctx())  # type: ignore[arg-type]
    try:
        end = time.monotonic() + 5
        while out.sent < 3 and time.monotonic() < end:
            out.consume(pipe.step(time.perf_counter()))
            time.sleep(0.004)
        for s in (a, b):
            got = decode(s.recv(65536))
            assert got[0][0] == "/VMC/Ext/OK"
    finally:
        out.close()
        a.close()
        b.close()
    assert out.sent >= 3 and out.errors == 0 and out.health().health is Health.OK


SMALL_RIG = """
[rig]
joints = [
  { name = "pelvis", kind = "ball", offset = [0, 1, 0] },
  { name = "spine", parent = "pelvis", kind = "ball", offset = [0, 0.2, 0] },
  { name = "shoulder_l", parent = "spine", kind = "ball", offset = [0.2, 0.3, 0] },
  { name = "shoulder_r", parent = "spine", kind = "ball", offset = [-0.2, 0.3, 0] },
  { name = "elbow_l", parent = "shoulder_l", kind = "hinge", axis = [0, -1, 0], offset = [0.3, 0, 0] },
]
[[devices]]
name = "sig"
driver = "signal"
[devices.options]
channels = [{ name = "a" }]
[[outputs]]
name = "v"
kind = "vmc"
[outputs.options]
"""


def test_config_errors_name_the_key(tmp_path: Path) -> None:
    assert "error" not in _check(tmp_path, "")
    for extra, expected in (
        ('bone_map = { LeftUpperarm = "shoulder_l" }', "did you mean 'LeftUpperArm'"),
        ('bone_map = { LeftUpperArm = "shoulder_x" }', "a joint of the rig"),
        ('bone_map = { LeftLowerArm = "shoulder_r" }', "a joint below 'shoulder_l'"),
        ('preset = "none"', "a joint for 'Hips'"),
        ('blend_map = { Blink = "nowhere/x" }', "a dof, a binding target or a channel"),
        ('destinations = ["127.0.0.1:99999"]', "destinations[0]"),
        ('root = "spine"', "an ancestor of 'pelvis'"),
        ('tpose = { "shoulder_l.q" = 45 }', "a dof of the rig"),
    ):
        message = error_of(tmp_path, SMALL_RIG + extra)
        assert "outputs[0].options" in message and expected in message, message


def _check(tmp_path: Path, extra: str) -> str:
    from puppet.config import load
    from tests.configs import write

    load(write(tmp_path, SMALL_RIG + extra))
    return "ok"


def test_rotation_is_exactly_the_mirrored_local() -> None:
    msgs = frame_messages({"head.y": 30.0})
    head = next(a for addr, a in msgs if addr == "/VMC/Ext/Bone/Pos" and a[0] == "Head")
    # the head turns toward its left (+X in the rig): in Unity toward −X, a turn about −Y there
    forward = matrix(head[4:8]) @ np.array([0.0, 0.0, 1.0])
    assert forward[0] < -0.4 and np.isclose(forward[2], np.cos(np.radians(30)), atol=1e-6)


def test_a_destination_that_refuses_faults_the_output_and_it_retries() -> None:
    pipe, _ = demo_frame()
    # a broadcast address without SO_BROADCAST: every sendto fails with EACCES
    out = VmcOutput("v", VmcOptions(destinations=("255.255.255.255:39539",)), MONOTONIC)

    class Ctx:
        skeleton = pipe.skeleton
        target_names = pipe.mapping.names
        channel_names = staticmethod(tuple)

    out.start(Ctx())  # type: ignore[arg-type]
    try:
        end = time.monotonic() + 5
        while (out.errors < 2 or out.health().retries < 1) and time.monotonic() < end:
            out.consume(pipe.step(time.perf_counter()))
            time.sleep(0.004)
    finally:
        out.close()
    status = out.health()
    assert status.health is Health.FAULT and "cannot send to 255.255.255.255" in status.detail
    assert out.errors >= 2 and status.retries >= 1 and out.sent == 0


def test_a_rig_that_rests_in_another_pose_sends_rotations_from_its_tpose() -> None:
    # as if the rig's T-pose had the left arm at shoulder_l.z = 45° (an A-pose rig at zero)
    tpose = {"shoulder_l.z": 45.0}
    at_tpose = frame_messages({"shoulder_l.z": 45.0}, tpose=tpose)
    bones = {a[0]: a[1:] for addr, a in at_tpose if addr == "/VMC/Ext/Bone/Pos"}
    for bone in ("LeftUpperArm", "LeftLowerArm", "LeftHand", "RightUpperArm"):
        assert np.allclose(bones[bone][3:], [0, 0, 0, 1], atol=1e-7), bone  # the avatar's T-pose
    # 80° above its T-pose raises the avatar's left arm 80°, as from zero without tpose
    raised = receiver_world(frame_messages({"shoulder_l.z": 125.0}, tpose=tpose), demo_parents())
    arm = raised["LeftUpperArm"][:3, :3] @ np.array([-1.0, 0.0, 0.0])
    assert np.allclose(arm, [-np.cos(np.radians(80)), np.sin(np.radians(80)), 0.0], atol=1e-6)
    # at zero such a rig is 45° below its T-pose: the avatar's arm goes down
    down = receiver_world(frame_messages({}, tpose=tpose), demo_parents())
    arm = down["LeftUpperArm"][:3, :3] @ np.array([-1.0, 0.0, 0.0])
    assert np.allclose(arm, [-np.cos(np.radians(45)), -np.sin(np.radians(45)), 0.0], atol=1e-6)

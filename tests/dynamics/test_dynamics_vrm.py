"""A VRM's spring bones (VRMC_springBone 1.0, 0.x secondaryAnimation) as ``[[dynamics]]``
chains: parameters converted, colliders in the rig frame, the motion a VRM viewer shows,
and bad extension data reported in one line."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pygltflib
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from puppet.character import load_character
from puppet.character.rig import SPRING_MASS, VRM_FRAME_HZ
from puppet.config import load
from puppet.errors import ConfigError

BLOCKMAN = Path(__file__).resolve().parents[2] / "configs" / "characters" / "blockman.vrm"


def _gltf() -> pygltflib.GLTF2:
    return pygltflib.GLTF2().load_binary(str(BLOCKMAN))


def _node(g: pygltflib.GLTF2, name: str) -> int:
    return next(i for i, n in enumerate(g.nodes) if n.name == name)


def vrm1(tmp_path: Path, spring: dict[str, Any]) -> Path:
    g = _gltf()
    g.extensions["VRMC_springBone"] = spring
    g.extensionsUsed = [*g.extensionsUsed, "VRMC_springBone"]
    path = tmp_path / "springy.vrm"
    g.save_binary(str(path))
    return path


def tail_spring(g: pygltflib.GLTF2, **joint: Any) -> dict[str, Any]:
    nodes = [_node(g, f"Tail{i}") for i in range(1, 5)]
    return {
        "specVersion": "1.0",
        "colliders": [
            {
                "node": _node(g, "Hips"),
                "shape": {"sphere": {"offset": [0, 0, -0.1], "radius": 0.1}},
            },
            {  # LeftUpLeg's node is turned half a turn about z: its +y points down the leg
                "node": _node(g, "LeftUpLeg"),
                "shape": {"capsule": {"offset": [0, 0, 0], "tail": [0, 0.4, 0], "radius": 0.07}},
            },
        ],
        "colliderGroups": [{"name": "body", "colliders": [0, 1]}],
        "springs": [
            {
                "name": "tail",
                "joints": [{"node": n, **joint} for n in nodes],
                "colliderGroups": [0],
            },
            {
                "name": "ear.L",
                "joints": [{"node": _node(g, "LeftEar1")}, {"node": _node(g, "LeftEar2")}],
            },
        ],
    }


def config(tmp_path: Path, vrm: Path, extra: str = "") -> Path:
    cfg = tmp_path / "c.toml"
    cfg.write_text(f'[rig]\nfile = "{vrm}"\n{extra}')
    return cfg


def test_vrm1_springs_become_dynamics_chains(tmp_path: Path) -> None:
    g = _gltf()
    spring = tail_spring(g, stiffness=2.0, dragForce=0.3, gravityPower=0.5, hitRadius=0.03)
    cfg = load(config(tmp_path, vrm1(tmp_path, spring)))
    chains = {c.name: c for c in cfg.sections["dynamics"].chains}
    assert set(chains) == {"tail", "ear_L"}
    tail = chains["tail"]
    assert (tail.root, tail.tip) == ("Tail1", "Tail4")
    char = cfg.sections["character"]
    pos = {j.name: j.position for j in char.joints}
    mean = np.mean([np.linalg.norm(pos[f"Tail{i + 1}"] - pos[f"Tail{i}"]) for i in (1, 2, 3)])
    m = SPRING_MASS
    assert tail.mass == m
    assert tail.drag == pytest.approx(-math.log(0.7) * m * VRM_FRAME_HZ)
    assert tail.stiffness == pytest.approx(m * VRM_FRAME_HZ * 2.0 / mean)
    assert tail.gravity_power == pytest.approx(VRM_FRAME_HZ * 0.5)
    assert tail.radius == pytest.approx(0.03)
    sphere, capsule = tail.colliders
    assert sphere.shape == "sphere" and sphere.joint == "Hips"
    np.testing.assert_allclose(sphere.offset, (0, 0, -0.1), atol=1e-6)
    assert capsule.shape == "capsule" and capsule.radius == pytest.approx(0.07)
    np.testing.assert_allclose(capsule.tail, (0, -0.4, 0), atol=1e-6)  # down the leg, rig frame
    ear = chains["ear_L"]  # the spec's defaults: stiffness 1, drag 0.4, no gravity, no radius
    assert ear.drag == pytest.approx(-math.log(0.6) * m * VRM_FRAME_HZ)
    assert ear.gravity_power == 0.0 and ear.radius == 0.0 and ear.colliders == ()


def test_config_chains_win_and_springs_can_be_off(tmp_path: Path) -> None:
    g = _gltf()
    vrm = vrm1(tmp_path, tail_spring(g))
    own = '[[dynamics]]\nname = "mine"\nroot = "Tail2"\ntip = "Tail4"\n'
    cfg = load(config(tmp_path, vrm, own))
    assert [c.name for c in cfg.sections["dynamics"].chains] == ["mine", "ear_L"]
    fixed = '[[rig.joints]]\nname = "LeftEar1"\nkind = "fixed"\n'
    stiff = load(config(tmp_path, vrm, fixed))  # a joint made fixed: its chain swings no more
    assert [c.name for c in stiff.sections["dynamics"].chains] == ["tail"]
    off = load(config(tmp_path, vrm, "springs = false\n"))
    assert "dynamics" not in off.sections
    with pytest.raises(ConfigError, match=r"rig\.springs.*true or false"):
        load(config(tmp_path, vrm, "springs = 1\n"))


def vrm0(tmp_path: Path, secondary: dict[str, Any]) -> Path:
    g = _gltf()
    v1 = g.extensions.pop("VRMC_vrm")
    bones = [{"bone": b, "node": v["node"]} for b, v in v1["humanoid"]["humanBones"].items()]
    g.extensions["VRM"] = {"specVersion": "0.0", "humanoid": {"humanBones": bones},
                           "secondaryAnimation": secondary}  # fmt: skip
    g.nodes[_node(g, "Blockman")].rotation = [0.0, 1.0, 0.0, 0.0]  # 0.x faces −Z
    # and a 0.x exporter mirrors z rather than turning nodes: the hips' frame is the file's
    g.nodes[_node(g, "Hips")].rotation = [0.0, 1.0, 0.0, 0.0]
    g.extensionsUsed = ["VRM"]
    path = tmp_path / "old.vrm"
    g.save_binary(str(path))
    return path


def test_vrm0_bone_groups_swing_every_bone_below_their_roots(tmp_path: Path) -> None:
    g = _gltf()
    secondary = {
        "boneGroups": [
            {
                "comment": "tail",
                "stiffiness": 1.5,
                "dragForce": 0.5,
                "gravityPower": 0.2,
                "gravityDir": {"x": 1.0, "y": 0.0, "z": 0.0},  # Unity's +x: the figure's right
                "hitRadius": 0.025,
                "bones": [_node(g, "Tail1")],
                "colliderGroups": [0],
            }
        ],
        "colliderGroups": [
            {
                "node": _node(g, "Hips"),
                "colliders": [{"offset": {"x": 0.1, "y": 0, "z": 0.05}, "radius": 0.09}],
            }
        ],
    }
    cfg = load(config(tmp_path, vrm0(tmp_path, secondary)))
    (tail,) = cfg.sections["dynamics"].chains
    assert (tail.name, tail.root, tail.tip) == ("tail_Tail1", "Tail1", "Tail4_tail")
    char = cfg.sections["character"]
    pos = {j.name: j.position for j in char.joints}
    past = pos["Tail4_tail"] - pos["Tail4"]
    assert np.linalg.norm(past) == pytest.approx(0.07)  # UniVRM's tail past a leaf
    along = (pos["Tail4"] - pos["Tail3"]) / np.linalg.norm(pos["Tail4"] - pos["Tail3"])
    np.testing.assert_allclose(past / 0.07, along, atol=1e-6)
    assert tail.drag == pytest.approx(-math.log(0.5) * SPRING_MASS * VRM_FRAME_HZ)
    np.testing.assert_allclose(tail.gravity_dir, (-1.0, 0.0, 0.0))  # the figure's right: −x
    (col,) = tail.colliders
    # Unity (0.1, 0, 0.05) → glTF (0.1, 0, −0.05) → turned to face +Z
    np.testing.assert_allclose(col.offset, (-0.1, 0.0, 0.05), atol=1e-6)
    assert tail.radius == pytest.approx(0.025)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda s: s["springs"][0]["joints"][1].update(stiffness="stiff"), r"joints\[1\]\.stiffness"),
        (lambda s: s["springs"][0]["joints"][2].update(dragForce=1.5), r"dragForce.*\[0, 1\]"),
        (lambda s: s["springs"][0]["joints"].reverse(), r"joints\[1\]\.node.*a child of"),
        (lambda s: s["springs"][0].update(colliderGroups=[3]), r"colliderGroups\[0\].*< 1"),
        (lambda s: s["colliders"][0].update(shape={"box": {}}), r"colliders\[0\]\.shape.*sphere or"),
        (lambda s: s["colliders"][1].update(node=999), r"colliders\[1\]\.node"),
        (lambda s: s["springs"][1].update(joints=s["springs"][0]["joints"][2:]),
         r"springs\[1\]\.joints\[0\]\.node.*no other spring.*'tail'"),
    ],
)  # fmt: skip
def test_bad_spring_data_is_one_line_naming_the_key(
    tmp_path: Path, edit: Any, message: str
) -> None:
    spring = tail_spring(_gltf())
    edit(spring)
    with pytest.raises(ConfigError, match=message) as err:
        load_character(vrm1(tmp_path, spring))
    text = str(err.value)
    assert "\n" not in text and "springy.vrm" in text and "VRMC_springBone" in text


# --- the motion: what a VRM viewer does, frame by frame ---------------------------------


def vrm_viewer_chain(
    anchor: np.ndarray, rest: np.ndarray, frames: int, s: float, d: float, gp: float
) -> np.ndarray:
    """three-vrm's per-frame spring update (60 fps) of a chain hanging from a still anchor.

    Each tail: inertia × (1 − drag), + stiffness·dt toward the bone's rest direction
    (turned with its simulated parent), + gravityPower·dt down; bone length kept.
    Returns the tails' positions per frame (frames, N, 3).
    """
    dt = 1.0 / VRM_FRAME_HZ
    n = len(rest)
    lengths = np.linalg.norm(np.diff(np.vstack([anchor, rest]), axis=0), axis=1)
    cur = rest.copy()
    prev = rest.copy()
    rest_dirs = np.diff(np.vstack([anchor, rest]), axis=0) / lengths[:, None]
    out = np.zeros((frames, n, 3))
    for f in range(frames):
        head = anchor.copy()
        turn = np.eye(3)
        for i in range(n):
            axis = turn @ rest_dirs[i]
            nxt = cur[i] + (cur[i] - prev[i]) * (1 - d) + axis * s * dt
            nxt = nxt + np.array([0.0, -1.0, 0.0]) * gp * dt
            v = nxt - head
            nxt = head + v / np.linalg.norm(v) * lengths[i]
            prev[i], cur[i] = cur[i], nxt
            new_dir = (nxt - head) / lengths[i]
            turn = _arc(axis, new_dir) @ turn
            head = nxt
        out[f] = cur
    return out


def _arc(u: np.ndarray, w: np.ndarray) -> np.ndarray:
    v = np.cross(u, w)
    c = float(u @ w)
    k = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + k + k @ k / (1 + c)


def _both(n_bones: int, s: float, d: float, gp: float) -> tuple[np.ndarray, np.ndarray, float]:
    """The tail tips, frame by frame: the VRM viewer's and the ``[[dynamics]]`` chain's."""
    from dyn_rigs import BONE, Runner, skeleton, stage, still

    from puppet.character.model import Character, CharacterJoint, Spring
    from puppet.character.rig import spring_tables
    from puppet.rig import ForwardKinematics, Pose

    sk = skeleton(n_bones)  # a horizontal chain of 10 cm bones off a still root
    names = (*(f"b{i}" for i in range(n_bones)), "end")
    rest_pose = Pose(sk)
    ForwardKinematics(sk).compute(rest_pose)
    at = [rest_pose.world[sk.index[n], :3, 3].copy() for n in names]
    joints = tuple(CharacterJoint(n, i - 1, -1, _at(p)) for i, (n, p) in enumerate(zip(names, at)))
    char = Character(Path("x.vrm"), "vrm1", joints, springs=(Spring("c", names, s, d, gp),))
    (table,) = spring_tables(char)
    table = {k: v for k, v in table.items() if k not in ("name", "root", "tip")}
    run = Runner(sk, stage(sk, **table))
    frames = 240  # four seconds
    ref = vrm_viewer_chain(at[0], np.array(at[1:]), frames, s, d, gp)[:, -1]
    ours = []
    for f in range(frames + 1):
        run.tick(f / VRM_FRAME_HZ, still)
        ours.append(run.pose.world[sk.index["end"], :3, 3].copy())
    return ref, np.array(ours)[1:], n_bones * BONE


@pytest.mark.parametrize(("s", "d", "gp"), [(1.0, 0.3, 0.6), (2.0, 0.4, 0.3), (0.5, 0.2, 0.2)])
@pytest.mark.parametrize(("bones", "path_tol"), [(1, 0.08), (2, 0.15)])
def test_a_vrm_chain_sags_and_settles_as_a_vrm_viewer_shows_it(
    s: float, d: float, gp: float, bones: int, path_tol: float
) -> None:
    ref, tip, reach = _both(bones, s, d, gp)
    assert ref[-1, 1] < 1.0 - 0.05 * reach  # the viewer's chain sags
    assert np.linalg.norm(tip[-1] - ref[-1]) < 0.005 * reach  # to the same pose
    assert np.abs(tip - ref).max() < path_tol * reach  # along nearly the same way


def test_a_long_vrm_chain_settles_on_the_viewers_pose() -> None:
    """Six bones: the same rest under gravity; on the way a viewer's coarse 60 Hz
    step swings it differently (docs/dynamics.md), so only the rest is compared."""
    ref, tip, reach = _both(6, 1.0, 0.3, 0.6)
    assert np.linalg.norm(tip[-1] - ref[-1]) < 0.005 * reach
    assert np.linalg.norm(tip[-1] - tip[-30]) < 1e-3 * reach  # settled


def _at(p: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, 3] = p
    return out


_ANY = st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),  # what JSON can carry
    st.integers(-(10**12), 10**12),
    st.booleans(),
    st.text(max_size=3),
    st.none(),
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    key=st.sampled_from(["stiffness", "dragForce", "gravityPower", "hitRadius", "gravityDir"]),
    value=st.one_of(_ANY, st.lists(_ANY, max_size=4)),
    radius=_ANY,
)
def test_any_spring_value_loads_or_is_one_line_about_the_vrm(
    tmp_path: Path, key: str, value: Any, radius: Any
) -> None:
    g = _gltf()
    spring = tail_spring(g, **{key: value})
    spring["colliders"][0]["shape"]["sphere"]["radius"] = radius
    try:
        cfg = load(config(tmp_path, vrm1(tmp_path, spring)))
    except ConfigError as exc:
        text = str(exc)
        assert "\n" not in text and "VRMC_springBone" in text and "springy.vrm" in text
    else:
        for chain in cfg.sections["dynamics"].chains:
            assert math.isfinite(chain.stiffness) and math.isfinite(chain.gravity_power)


def test_rig_show_prints_the_chains_as_config(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import tomllib

    from puppet.cli import main

    vrm = vrm1(tmp_path, tail_spring(_gltf(), stiffness=2.0))
    assert main(["rig", "show", str(vrm)]) == 0
    out = capsys.readouterr().out
    block = out[out.index("# [[dynamics]]") :].split("\n\n")[0]
    toml = "\n".join(line[2:] for line in block.splitlines() if line.startswith("#"))
    shown = tomllib.loads(toml)["dynamics"]
    loaded = load(config(tmp_path, vrm)).sections["dynamics"].chains
    assert [t["name"] for t in shown] == [c.name for c in loaded]
    assert shown[0]["stiffness"] == pytest.approx(loaded[0].stiffness, rel=1e-6)
    assert len(shown[0]["colliders"]) == 2

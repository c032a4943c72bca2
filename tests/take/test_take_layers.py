"""Playback and layered-pass layers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from take_helpers import small_skeleton

from puppet.errors import TakeError
from puppet.take.convert import write_solved_take
from puppet.take.layers import PassLayer, PlaybackLayer, resolve_armed
from puppet.take.reader import read_take


@pytest.fixture
def ramp_take(tmp_path: Path):  # type: ignore[no-untyped-def]
    sk = small_skeleton()
    times = np.arange(0, 10.01, 0.1)
    q = np.outer(times, np.ones(sk.n_dofs))  # every dof = take time
    return read_take(write_solved_take(tmp_path / "r.mcap", sk, times + 100.0, q, name="r")), sk


def test_playback_speed_start_loop(ramp_take) -> None:  # type: ignore[no-untyped-def]
    take, sk = ramp_take
    layer = PlaybackLayer(take, sk, speed=2.0, start=1.0)
    q = np.zeros(sk.n_dofs)
    layer.apply(50.0, q)
    assert np.allclose(q, 1.0)
    layer.apply(51.25, q)
    assert np.allclose(q, 3.5)
    assert not layer.finished(51.25) and layer.finished(55.0)
    looped = PlaybackLayer(take, sk, loop=True)
    looped.apply(0.0, q)
    looped.apply(12.5, q)
    assert np.allclose(q, 2.5)
    with pytest.raises(TakeError):
        PlaybackLayer(take, sk, start=11.0)


def test_pass_layer_pre_roll_punch_and_crossfade(ramp_take) -> None:  # type: ignore[no-untyped-def]
    take, sk = ramp_take
    layer = PassLayer(take, sk, ["knee"], punch_in=4.0, punch_out=6.0, pre_roll=1.0, crossfade=0.5)
    knee = sk.dof_index["knee"]
    live = -7.0

    def at(t_since_start: float) -> np.ndarray:
        q = np.full(sk.n_dofs, live)
        layer.apply(t_since_start, q)
        return q

    q = at(0.0)  # take time 3.0 (pre-roll): all from the take
    assert np.allclose(q, 3.0)
    q = at(1.25)  # take time 4.25: halfway through the crossfade in
    w = layer.weight
    assert 0 < w < 1 and np.isclose(q[knee], 4.25 * (1 - w) + live * w)
    q = at(2.0)  # take time 5.0: armed dof is live, the rest plays back
    assert q[knee] == live and np.allclose(np.delete(q, knee), 5.0)
    q = at(3.6)  # take time 6.6: after punch-out + fade, back to the take
    assert np.allclose(q, 6.6)
    # Continuity across punch-in: no jump larger than the motion itself.
    layer2 = PassLayer(take, sk, ["knee"], punch_in=4.0, punch_out=6.0, pre_roll=1.0, crossfade=0.5)
    values = []
    for t in np.arange(0, 3.5, 0.01):
        q = np.full(sk.n_dofs, live)
        layer2.apply(t, q)
        values.append(q[knee])
    assert np.max(np.abs(np.diff(values))) < 0.5


def test_arming_by_joint_dof_and_unknown() -> None:
    sk = small_skeleton()
    assert resolve_armed(["pelvis"], sk) == ["pelvis.z", "pelvis.x", "pelvis.y"]
    assert resolve_armed(["knee", "pelvis.x"], sk) == ["knee", "pelvis.x"]
    with pytest.raises(TakeError):
        resolve_armed(["nothing"], sk)


def test_crossfade_slerps_an_armed_ball_joint(tmp_path: Path) -> None:
    """The fade turns the joint the short way at constant angular speed (FK checks it)."""
    from puppet.anim import quat
    from puppet.rig import ForwardKinematics, Pose

    sk = small_skeleton()
    pelvis = [sk.dof_index[d] for d in ("pelvis.z", "pelvis.x", "pelvis.y")]
    times = np.arange(0, 4.01, 0.1)
    q_take = np.zeros((len(times), sk.n_dofs))
    q_take[:, pelvis] = np.radians([80.0, 50.0, -70.0])  # held in the take
    take = read_take(write_solved_take(tmp_path / "b.mcap", sk, times, q_take, name="b"))
    live_euler = np.radians([-60.0, -40.0, 90.0])
    layer = PassLayer(
        take, sk, ["pelvis"], punch_in=1.0, punch_out=3.0, pre_roll=0.0, crossfade=1.0
    )
    pose, fk = Pose(sk), ForwardKinematics(sk)
    start = quat.from_euler(q_take[0, pelvis], "zxy")
    end = quat.from_euler(live_euler, "zxy")
    total = float(quat.angle_between(start, end))
    assert total > np.radians(100)
    euler = []
    for t in np.arange(0.0, 2.01, 0.02):
        q = np.zeros(sk.n_dofs)
        q[pelvis] = live_euler
        layer.apply(t, q)
        w = layer.weight
        euler.append(q[pelvis].copy())
        pose.q[:] = q
        fk.compute(pose)
        got = quat.from_matrix(pose.world[sk.index["pelvis"], :3, :3])
        # On the great circle from take to live, at the weight's share of the angle.
        assert np.isclose(float(quat.angle_between(got, start)), w * total, atol=1e-9)
        assert np.isclose(float(quat.angle_between(got, end)), (1 - w) * total, atol=1e-9)
        assert q[sk.dof_index["knee"]] == 0.0  # unarmed: the take
    assert np.allclose(euler[0], q_take[0, pelvis]) and np.allclose(euler[-1], live_euler)
    assert np.max(np.abs(np.diff(euler, axis=0))) < np.radians(15)  # continuous angles
    # Blending the Euler angles per dof leaves that great circle at mid-fade.
    mid = quat.from_euler((q_take[0, pelvis] + live_euler) / 2, "zxy")
    assert float(quat.angle_between(mid, quat.slerp(start, end, 0.5))) > np.radians(10)


def test_partly_armed_ball_joint_blends_per_dof(tmp_path: Path) -> None:
    sk = small_skeleton()
    times = np.arange(0, 4.01, 0.1)
    take = read_take(
        write_solved_take(
            tmp_path / "p.mcap", sk, times, np.ones((len(times), sk.n_dofs)), name="p"
        )
    )
    layer = PassLayer(take, sk, ["pelvis.x"], punch_in=1.0, pre_roll=0.0, crossfade=1.0)
    assert layer.balls == []
    q = np.zeros(sk.n_dofs)
    layer.apply(0.0, q)
    q[:] = 0.0  # the live pose
    layer.apply(0.5, q)  # take time 1.5: mid-fade
    w = layer.weight
    assert 0 < w < 1 and np.isclose(q[sk.dof_index["pelvis.x"]], 1 - w)

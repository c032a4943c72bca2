"""take fill: gaps from NaN and stale input, filled by splines; long gaps refused."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from puppet.anim.quat import angle_between, from_euler
from puppet.cli import main
from puppet.rig import JointKind, JointSpec, Skeleton
from puppet.take.convert import import_bvh, write_solved_take
from puppet.take.fill import fill_take, find_gaps
from puppet.take.keys import joint_angle_error, rotation_groups
from puppet.take.reader import read_take
from puppet.take.writer import TakeWriter

BVH = Path(__file__).resolve().parents[2] / "puppet" / "data" / "bvh" / "mocapbank-sample.bvh"


def _rig() -> Skeleton:
    return Skeleton(
        [
            JointSpec("hip", None, (0.0, 1.0, 0.0), JointKind.FREE, order="zxy"),
            JointSpec("knee", "hip", (0.0, -0.5, 0.0), JointKind.HINGE, axis=(1.0, 0.0, 0.0)),
        ]
    )


def test_smooth_motion_is_filled_exactly(tmp_path: Path) -> None:
    """A parabola (translation, hinge) and a constant-speed spin are what the splines reproduce."""
    sk = _rig()
    t = np.arange(120) / 60.0
    q = np.zeros((len(t), sk.n_dofs))
    q[:, 0] = 0.3 * t**2 - t  # hip.tx
    q[:, 6] = 0.2 + 0.5 * t - 0.1 * t**2  # knee
    q[:, 3] = 2.5 * t  # hip.z: a spin past 180°
    truth = q.copy()
    q[40:55, [0, 6]] = np.nan
    q[70:90, 3:6] = np.nan
    path = write_solved_take(tmp_path / "g.mcap", sk, t, q, name="g")
    take = read_take(path)
    gaps = find_gaps(take)
    assert {(g.joint, g.first, g.last) for g in gaps} == {
        ("hip", 40, 54), ("hip", 70, 89), ("knee", 40, 54)
    }  # fmt: skip
    filled = fill_take(take, gaps)
    assert np.all(np.isfinite(filled))
    assert np.allclose(filled[:, [0, 6]], truth[:, [0, 6]], atol=1e-9)
    err = angle_between(from_euler(filled[:, 3:6], "zxy"), from_euler(truth[:, 3:6], "zxy"))
    assert float(err.max()) < 1e-6
    outside = np.ones(len(t), bool)
    outside[40:55] = outside[70:90] = False
    assert np.array_equal(filled[outside], truth[outside])


def test_gaps_cut_from_a_real_clip_fill_close(tmp_path: Path) -> None:
    """Gaps of up to 5 frames (1/6 s) cut from 30 Hz mocap come back within 2°."""
    take = read_take(import_bvh(BVH, tmp_path / "m.mcap"))
    sk = take.skeleton()
    rng = np.random.default_rng(7)
    q = take.q.copy()
    for _ in range(25):
        spec = sk.joints[int(rng.integers(0, sk.n_joints))]
        cols = [take.dofs.index(d) for d, _, _ in spec.dofs()]
        a = int(rng.integers(5, len(q) - 10))
        q[a : a + int(rng.integers(1, 6)), cols] = np.nan
    gappy = read_take(write_solved_take(tmp_path / "g.mcap", sk, take.times, q, name="g"))
    filled = fill_take(gappy, find_gaps(gappy))
    for _joint, order, names in rotation_groups(sk, take.dofs):
        c = [take.dofs.index(n) for n in names]
        err = joint_angle_error(order, np.degrees(take.q[:, c]), np.degrees(filled[:, c]))
        assert float(err.max()) < 2.0


def _stale_take(path: Path) -> Path:
    """A recorded-like take: channel dev/a drives the knee and is stale for 10 frames."""
    sk = _rig()
    from puppet.take.rigdata import skeleton_to_dict

    config = '[[bindings]]\ntarget = "knee"\nchannel = "dev/a"\n'
    header = {"name": "s", "start_time": 0.0, "config": config, "rig": skeleton_to_dict(sk),
              "dofs": list(sk.dof_names), "targets": [], "channels": []}  # fmt: skip
    w = TakeWriter(path, header)
    for i in range(100):
        t = i / 100
        q = np.zeros(sk.n_dofs)
        q[0] = 0.1 * t
        q[6] = np.sin(2 * t) if not 40 <= i < 50 else 0.0  # held at rest while stale
        stale = [0] if 40 <= i < 50 else []
        w.solved(t, q, i, i, stale, ["dev/a", "dev/b"] if i == 0 else None)
    return w.finish()


def test_stale_input_is_a_gap_and_filled_spans_are_events(tmp_path: Path) -> None:
    src = _stale_take(tmp_path / "s.mcap")
    out = tmp_path / "f.mcap"
    assert main(["take", "fill", str(src), "--max-gap", "0.2", "--out", str(out)]) == 0
    take = read_take(out)
    t = take.times
    assert np.allclose(take.dof("knee")[40:50], np.sin(2 * t[40:50]), atol=1e-3)
    assert np.array_equal(take.dof("hip.tx"), 0.1 * t)  # the fresh joint is untouched
    fills = [e for e in take.events if e["kind"] == "fill"]
    assert len(fills) == 1
    assert fills[0]["data"]["joint"] == "knee" and "dev/a" in fills[0]["data"]["cause"]
    assert fills[0]["data"]["t0"] == pytest.approx(0.40) and fills[0]["data"]["frames"] == 10
    # Frames keep their record of what was stale.
    assert take.frames[45] is not None and take.frames[45][1] == [0]


def test_gap_over_max_gap_is_refused_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = _stale_take(tmp_path / "s.mcap")
    out = tmp_path / "f.mcap"
    assert main(["take", "fill", str(src), "--max-gap", "0.05", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "knee" in err and "0.400" in err and "--max-gap" in err
    assert not out.exists()


def test_nan_only_ignores_staleness_and_json_lists_gaps(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    src = _stale_take(tmp_path / "s.mcap")
    out = tmp_path / "f.mcap"
    code = main(
        ["take", "fill", str(src), "--max-gap", "0.05", "--nan-only", "--out", str(out), "--json"]
    )
    assert code == 0
    assert json.loads(capsys.readouterr().out)["gaps"] == []


def test_health_events_mark_a_device_stale(tmp_path: Path) -> None:
    sk = _rig()
    q = np.tile(np.linspace(0, 1, 60)[:, None], (1, sk.n_dofs))
    path = tmp_path / "h.mcap"
    from puppet.take.rigdata import skeleton_to_dict

    header = {"name": "h", "start_time": 0.0, "rig": skeleton_to_dict(sk), "dofs": list(sk.dof_names),
              "config": '[[bindings]]\ntarget = "hip.x"\nchannel = "imu/pitch"\n'}  # fmt: skip
    w = TakeWriter(path, header)
    for i in range(60):
        w.solved(i / 60, q[i], i)
    w.event(0.5, "health", {"device": "imu", "health": "offline", "detail": "unplugged"})
    w.event(0.6, "health", {"device": "imu", "health": "ok", "detail": ""})
    w.finish()
    take = read_take(path)
    (gap,) = find_gaps(take)  # the channel is known from the config's binding
    assert (gap.joint, gap.first, gap.last) == ("hip", 30, 35)
    assert gap.cause == "stale: imu/pitch"

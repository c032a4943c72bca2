"""Key reduction: the error bound is never exceeded; real clips reach the target ratio."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.anim.curves import Hermite
from puppet.anim.reduce import reduce_channel

BVH = Path(__file__).resolve().parents[2] / "puppet" / "data" / "bvh"


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=120),
    st.floats(0.0, 5.0),
    st.floats(0.001, 0.2),
)
def test_error_bound_never_exceeded(values: list[float], tol: float, dt: float) -> None:
    t = np.arange(len(values)) * dt
    keys = reduce_channel(t, values, tol)
    # Evaluate with an independent path: the generic Hermite curve class.
    curve = Hermite(keys.times, keys.values, keys.out_tangents, keys.in_tangents)
    err = np.abs(curve(t) - np.asarray(values))
    assert float(err.max()) <= tol + 1e-9 * max(1.0, float(np.max(np.abs(values))))
    assert len(keys) <= len(values)
    assert keys.times[0] == t[0]


@settings(max_examples=25, deadline=None)
@given(st.integers(20, 300), st.floats(0.0, 6.0), st.floats(0.01, 1.0))
def test_smooth_signals_reduce_well(n: int, phase: float, tol: float) -> None:
    t = np.linspace(0, 4, n)
    y = 30 * np.sin(1.3 * t + phase) + 5 * t
    keys = reduce_channel(t, y, tol)
    assert np.max(np.abs(keys.curve()(t) - y)) <= tol + 1e-9
    assert len(keys) <= max(2, n // 3) or n < 30


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=2, max_size=80),
    st.lists(st.floats(0.0, 3.0), min_size=2, max_size=80),
)
def test_per_sample_tolerance_is_kept(values: list[float], tols: list[float]) -> None:
    n = min(len(values), len(tols))
    t = np.arange(n) * 0.05
    y, tol = np.asarray(values[:n]), np.asarray(tols[:n])
    keys = reduce_channel(t, y, tol)
    assert np.all(np.abs(keys.curve()(t) - y) <= tol + 1e-9 * max(1.0, float(np.max(np.abs(y)))))


def _ball_take(tmp_path: Path, seed: int):  # type: ignore[no-untyped-def]
    """A take of a ball joint wandering on all three axes (a random walk, smoothed)."""
    from puppet.rig import JointKind, JointSpec, Skeleton
    from puppet.take.convert import write_solved_take
    from puppet.take.reader import read_take

    sk = Skeleton([JointSpec("hip", None, (0.0, 1.0, 0.0), JointKind.BALL, order="zxy")])
    rng = np.random.default_rng(seed)
    n = 240
    walk = np.cumsum(rng.normal(0.0, 0.02, (n, 3)), axis=0)
    kernel = np.ones(5) / 5
    q = np.column_stack([np.convolve(walk[:, i], kernel, mode="same") for i in range(3)])
    path = write_solved_take(tmp_path / f"b{seed}.mcap", sk, np.arange(n) / 30.0, q, name="b")
    return read_take(path), sk


def _fk_angle_error_deg(take, sk, red) -> np.ndarray:  # type: ignore[no-untyped-def]
    """Per frame: the angle between recorded and reduced orientation, through FK."""
    from puppet.rig import ForwardKinematics, Pose

    pose, fk = Pose(sk), ForwardKinematics(sk)
    reduced = np.column_stack([red.values_rad(d, take.times) for d in take.dofs])
    out = []
    for a, b in zip(take.q, reduced, strict=True):
        pose.q[:] = a
        fk.compute(pose)
        ra = pose.world[0, :3, :3].copy()
        pose.q[:] = b
        fk.compute(pose)
        rel = ra.T @ pose.world[0, :3, :3]
        out.append(np.degrees(np.arccos(np.clip((np.trace(rel) - 1) / 2, -1.0, 1.0))))
    return np.array(out)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_ball_joint_error_is_its_rotation_angle(tmp_path: Path, seed: int) -> None:
    from puppet.take.keys import reduce_take

    take, sk = _ball_take(tmp_path, seed)
    red = reduce_take(take, 0.1)
    angle = _fk_angle_error_deg(take, sk, red)
    assert angle.max() <= 0.1 + 1e-6
    assert np.isclose(red.max_err_deg, angle.max(), atol=1e-6)
    assert red.summary()["max_err_deg"] == red.max_err_deg
    assert red.rotations.max_error <= 0.1 + 1e-9  # and every Euler dof within it too
    assert red.summary()["ratio"] > 2.0


def test_per_dof_bounds_let_the_joint_angle_exceed_them(tmp_path: Path) -> None:
    """Why the angle is the measure: three dofs each within 0.1° add up beyond it."""
    from puppet.take.keys import reduce_take

    worst = []
    for seed in (1, 2, 3):
        take, sk = _ball_take(tmp_path, seed)
        red = reduce_take(take, 0.1, error="dof")
        assert red.rotations.max_error <= 0.1 + 1e-9
        worst.append(_fk_angle_error_deg(take, sk, red).max())
        assert red.summary()["ratio"] >= reduce_take(take, 0.1).summary()["ratio"]
    assert max(worst) > 0.1


def test_constant_channel_is_one_key() -> None:
    k = reduce_channel(np.arange(50.0), np.full(50, 3.0), 0.01)
    assert len(k) == 1 and k.values[0] == 3.0


def test_cubic_is_two_keys() -> None:
    t = np.linspace(0, 1, 200)
    k = reduce_channel(t, t**3 - t, 1e-9)
    assert len(k) == 2


@pytest.mark.slow
def test_mocap_clips_meet_ten_to_one_at_a_tenth_of_a_degree(tmp_path: Path) -> None:
    from puppet.take.convert import import_bvh
    from puppet.take.keys import reduce_take
    from puppet.take.reader import read_take

    clips = sorted(BVH.glob("*.bvh"))
    assert clips, f"no clips in {BVH}"
    for clip in clips:
        take = read_take(import_bvh(clip, tmp_path / f"{clip.stem}.mcap"))
        red = reduce_take(take, 0.1, 0.001)
        s = red.summary()
        assert s["max_err_deg"] <= 0.1
        assert red.translations.max_error <= 0.001
        assert s["ratio"] >= 10.0, (clip.name, s)


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 10_000),
    st.integers(3, 400),
    st.floats(0.001, 1.0),
    st.floats(0.0, 0.5),
)
def test_reduced_curve_within_tolerance_on_every_sample(
    seed: int, n: int, tol: float, noise: float
) -> None:
    """Mocap-like channels (a smooth random walk plus sensor noise, 120 Hz): the reduced
    curve (greedy placement, minimax re-fits, key removal) is within the tolerance at
    every sample, evaluated independently of the reducer."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 120.0
    walk = np.cumsum(np.cumsum(rng.normal(0, 0.05, n)))
    y = walk + rng.normal(0, noise, n)
    keys = reduce_channel(t, y, tol)
    curve = Hermite(keys.times, keys.values, keys.out_tangents, keys.in_tangents)
    assert float(np.max(np.abs(curve(t) - y))) <= tol + 1e-9 * max(1.0, float(np.max(np.abs(y))))
    assert np.all(np.diff(keys.times) > 0) and keys.times[0] == t[0]
    if n > 1 and len(keys) > 1:
        assert keys.times[-1] == t[-1]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10_000), st.integers(2, 240), st.floats(0.01, 0.5), st.floats(0.0, 0.2))
def test_grouped_channels_keep_the_combined_bound(
    seed: int, n: int, tol: float, noise: float
) -> None:
    """Three channels keyed against one combined error |M e| (a ball joint's angle):
    the combined error is within the tolerance at every sample, and no channel's
    own error exceeds what that allows."""
    from puppet.anim.reduce import reduce_group
    from puppet.take.keys import angle_metric

    rng = np.random.default_rng(seed)
    t = np.arange(n) / 120.0
    y = np.cumsum(np.cumsum(rng.normal(0, 0.3, (n, 3)), axis=0), axis=0) / 10
    y += rng.normal(0, noise, (n, 3))
    metric = angle_metric("zxy", y * 20)  # the axes turn as the joint does
    keys = reduce_group(t, y, tol, metric)
    err = np.column_stack([k.curve()(t) for k in keys]) - y
    combined = np.linalg.norm(np.einsum("nij,nj->ni", metric, err), axis=1)
    assert float(combined.max()) <= tol * (1 + 1e-9) + 1e-12
    assert all(k.times[0] == t[0] for k in keys)

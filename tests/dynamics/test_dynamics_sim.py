"""Spring chains: they lose energy, settle on the animated pose, stay out of colliders,
move the same at 250 Hz and 1 kHz, survive a whip crack and repeat bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from dyn_rigs import BONE, Runner, skeleton, stage, still, ticks
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

from puppet.dynamics.stage import DynamicsStage
from puppet.rig import Skeleton

SK = skeleton()
# a few examples of seconds of simulation each; shrinking them would take minutes
SLOW_PROPERTY = settings(max_examples=12, deadline=None,
                         phases=(Phase.explicit, Phase.reuse, Phase.generate))  # fmt: skip
CHAIN = [SK.dof_index[f"b{i}.{a}"] for i in range(4) for a in "zxy"]


def turn_to(angle: float, at: float = 0.0):  # type: ignore[no-untyped-def]
    """The root holds still, then turns by ``angle`` about y at time ``at`` (a step)."""
    ry = SK.dof_index["root.y"]

    def drive(t: float, q: np.ndarray) -> None:
        q[ry] = angle if t >= at else 0.0

    return drive


def swing(amplitude: float, hz: float, until: float = math.inf):  # type: ignore[no-untyped-def]
    """The root swings about y (smoothly) until ``until``, then holds."""
    ry = SK.dof_index["root.y"]

    def drive(t: float, q: np.ndarray) -> None:
        q[ry] = amplitude * math.sin(2 * math.pi * hz * min(t, until))

    return drive


def energy(dyn: DynamicsStage, stiffness: float, mass: float) -> float:
    """Kinetic plus spring energy of the chain about its animated pose (no gravity)."""
    x, x_prev, bones = dyn.particles()
    v = (x[:, 1:] - x_prev[:, 1:]) / dyn.groups[0].sim.h
    stretch = x[:, :-1] + bones - x[:, 1:]
    return float(0.5 * mass * (v**2).sum() + 0.5 * stiffness * (stretch**2).sum())


@SLOW_PROPERTY
@given(
    stiffness=st.floats(2.0, 50.0),
    ratio=st.floats(0.05, 0.5),  # damping ratio of one bone's spring
    mass=st.floats(0.01, 0.2),
    angle=st.floats(0.3, 2.0),
)
def test_energy_decays_after_a_kick(
    stiffness: float, ratio: float, mass: float, angle: float
) -> None:
    drag = 2.0 * ratio * math.sqrt(stiffness * mass)
    dyn = stage(SK, stiffness=stiffness, drag=drag, mass=mass)
    run = Runner(SK, dyn)
    drive = turn_to(angle, at=0.01)
    e = []
    for t in ticks(4.1, 250.0):
        run.tick(t, drive)
        e.append(energy(dyn, stiffness, mass))
    windows = np.array(e[3:1003]).reshape(-1, 100).max(axis=1)  # 0.4 s windows after the kick
    assert windows[0] > 0
    assert windows.max() <= 1.25 * windows[0]  # nothing pumps energy in
    assert windows[-1] < 0.5 * windows[0]  # the medium takes it out


def test_a_lightly_damped_chain_rings_down() -> None:
    dyn = stage(SK, stiffness=5.0, drag=0.1, mass=0.05)  # damping ratio ≈ 0.1
    run = Runner(SK, dyn)
    e = []
    for t in ticks(8.0, 250.0):
        run.tick(t, turn_to(1.0, at=0.01))
        e.append(energy(dyn, 5.0, 0.05))
    peak = max(e[:250])
    # amplitude decays like exp(−drag/2m · t): energy like exp(−drag/m · t), 1/e² a second
    assert max(e[-250:]) < peak * math.exp(-2.0 * 6.0)


@pytest.mark.parametrize("follow_parent", [False, True])
def test_settles_on_the_animated_pose(follow_parent: bool) -> None:
    dyn = stage(SK, stiffness=5.0, drag=0.2, mass=0.05, follow_parent=follow_parent)
    run = Runner(SK, dyn)
    # bones pulled in their parents' frames swing on longer (the swing is near resonance
    # and no bone's pull reaches back up the chain to damp its parent)
    seconds = 14.0 if follow_parent else 8.0
    q = run.run(ticks(seconds, 250.0), swing(0.8, 1.5, until=1.0))
    moved = np.abs(q[:250, CHAIN]).max()
    assert moved > 0.1  # it really swung while the root moved
    assert np.abs(q[-1, CHAIN]).max() < 1e-3  # and came back to the animated (rest) shape
    # FK of the settled pose: the tip where the animation puts it
    animated = Runner(SK, stage(SK))
    animated.tick(0.0, lambda t, q: swing(0.8, 1.5, until=1.0)(seconds, q))
    assert np.allclose(run.pose.position("end"), animated.pose.position("end"), atol=1e-4)


def test_gravity_sags_by_what_the_stiffness_allows() -> None:
    # bone i's spring holds the n − i particles below it: k·δᵢ = (n − i)·m·g, so a
    # level chain's tip drops about n(n + 1)/2 · m·g/k (small angles)
    dyn = stage(SK, stiffness=20.0, drag=0.3, mass=0.02, gravity_power=2.0)
    run = Runner(SK, dyn)
    run.run(ticks(6.0, 250.0), still)
    drop = 1.0 - run.pose.position("end")[1]
    assert drop == pytest.approx(10 * 0.02 * 2.0 / 20.0, rel=0.05)


def _lowest_gap(sk: Skeleton, run: Runner, centre: np.ndarray, r: float) -> float:
    pts = np.array([run.pose.position(f"b{i}") for i in range(1, 4)] + [run.pose.position("end")])
    return float((np.linalg.norm(pts - centre, axis=1) - r).min())


@SLOW_PROPERTY
@given(
    x=st.floats(-0.05, 0.05),
    z=st.floats(-0.35, -0.15),
    r=st.floats(0.03, 0.1),
    gravity=st.floats(1.0, 20.0),
)
def test_a_resting_chain_never_sinks_into_a_sphere(
    x: float, z: float, r: float, gravity: float
) -> None:
    # a sphere on the body, under the chain: gravity presses the chain onto it
    centre_local = (x, -r - 0.01, z)
    hit = 0.01
    dyn = stage(
        SK,
        stiffness=1.0,
        drag=0.2,
        mass=0.05,
        gravity_power=gravity,
        radius=hit,
        colliders=[{"joint": "body", "offset": list(centre_local), "radius": r}],
    )
    run = Runner(SK, dyn)
    worst = math.inf
    for t in ticks(4.0, 250.0):
        run.tick(t, still)
        if t > 0.5:
            x = dyn.particles()[0]
            centre = np.array(centre_local) + np.array([0.0, 1.0, 0.0])
            d = np.linalg.norm(x[0, 1:] - centre, axis=1) - (r + hit)
            worst = min(worst, float(d.min()))
    assert worst > -1e-3  # the particles, every tick
    assert _lowest_gap(SK, run, centre, r + hit) > -2e-3  # and the joints FK puts there


@pytest.mark.parametrize("follow_parent", [False, True])
def test_capsules_and_the_ground_hold_a_falling_chain(follow_parent: bool) -> None:
    sk = skeleton(direction=(0.0, 0.0, -1.0))
    dyn = stage(
        sk,
        follow_parent=follow_parent,
        stiffness=0.0,
        drag=0.3,
        mass=0.05,
        gravity_power=9.81,
        radius=0.01,
        ground=0.8,
        colliders=[
            {"joint": "body", "shape": "capsule", "offset": [-0.2, -0.1, -0.15],
             "tail": [0.2, -0.1, -0.15], "radius": 0.03},
        ],
    )  # fmt: skip
    run = Runner(sk, dyn)
    a, b = np.array([-0.2, 0.9, -0.15]), np.array([0.2, 0.9, -0.15])
    for t in ticks(5.0, 250.0):
        run.tick(t, still)
        x = dyn.particles()[0][0, 1:]
        assert x[:, 1].min() > 0.8 + 0.01 - 1e-6
        s = np.clip((x - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        gap = np.linalg.norm(x - (a + s[:, None] * (b - a)), axis=1) - 0.04
        assert gap.min() > -1e-3
    # it came to rest draped over the bar and on the floor: hanging down, not through
    assert run.pose.position("end")[1] < 0.9


def test_250_hz_and_1_khz_loops_move_the_same() -> None:
    q = {}
    for hz in (250.0, 1000.0):
        run = Runner(SK, stage(SK, stiffness=3.0, drag=0.05, mass=0.05, gravity_power=3.0))
        out = run.run(ticks(3.0, hz), swing(0.6, 1.2))
        q[hz] = out[:: int(hz // 250)]
    diff = np.abs(q[250.0][:, CHAIN] - q[1000.0][:, CHAIN]).max()
    swing_range = np.ptp(q[1000.0][:, CHAIN], axis=0).max()
    assert swing_range > 0.2
    assert diff < math.radians(0.5)


def test_jittery_tick_times_move_like_steady_ones() -> None:
    rng = np.random.default_rng(3)
    steady = ticks(3.0, 250.0)
    jitter = [t + (rng.uniform(-0.0015, 0.0015) if 0 < i < len(steady) - 1 else 0.0)
              for i, t in enumerate(steady)]  # fmt: skip
    ends = []
    for times in (steady, jitter):
        run = Runner(SK, stage(SK, stiffness=3.0, drag=0.05, mass=0.05))
        ends.append(run.run(times, swing(0.6, 1.2))[-1, CHAIN])
    assert np.abs(ends[0] - ends[1]).max() < math.radians(1.0)


@SLOW_PROPERTY
@given(
    jump=st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-100, 100)),
    spin=st.floats(-3.0, 3.0),
    stiffness=st.floats(0.0, 50.0),
    drag=st.floats(0.0, 0.5),
    follow_parent=st.booleans(),
)
def test_a_whip_crack_does_not_explode(
    jump: tuple[float, float, float],
    spin: float,
    stiffness: float,
    drag: float,
    follow_parent: bool,
) -> None:
    dofs = [SK.dof_index[f"root.t{a}"] for a in "xyz"]
    ry = SK.dof_index["root.y"]

    def drive(t: float, q: np.ndarray) -> None:  # the root teleports and spins at 0.1 s
        q[dofs] = jump if t >= 0.1 else (0.0, 0.0, 0.0)
        q[ry] = spin if t >= 0.1 else 0.0

    dyn = stage(SK, stiffness=stiffness, drag=drag, mass=0.05, gravity_power=9.81,
                follow_parent=follow_parent)  # fmt: skip
    run = Runner(SK, dyn)
    reach = 4 * BONE
    for t in ticks(1.0, 250.0):
        q = run.tick(t, drive)
        x, x_prev, _ = (a[0] for a in dyn.particles())
        assert np.isfinite(q).all() and np.isfinite(x).all()
        assert (np.linalg.norm(x - x[0], axis=1) <= reach + 1e-9).all()
        assert np.isfinite(run.pose.world).all()
        speed = np.linalg.norm(x - x_prev, axis=1) / dyn.groups[0].sim.h
        assert speed.max() < 2 * reach * 1000.0


def test_a_large_step_below_the_teleport_distance_stays_bounded() -> None:
    tx = SK.dof_index["root.tx"]

    def drive(t: float, q: np.ndarray) -> None:  # 0.3 m in one tick: less than the reach
        q[tx] = 0.3 if t >= 0.1 else 0.0

    dyn = stage(SK, stiffness=5.0, drag=0.1, mass=0.05)
    run = Runner(SK, dyn)
    out = run.run(ticks(9.0, 250.0), drive)
    assert np.isfinite(out).all()
    assert np.abs(out[-1, CHAIN]).max() < 1e-2  # it settled again


@pytest.mark.parametrize("follow_parent", [False, True])
def test_two_runs_are_bit_identical(follow_parent: bool) -> None:
    rng = np.random.default_rng(11)
    times = np.cumsum(rng.uniform(0.001, 0.008, 500)).tolist()
    outs = []
    for _ in range(2):
        run = Runner(SK, stage(SK, follow_parent=follow_parent,
                               stiffness=4.0, drag=0.05, mass=0.05, gravity_power=9.81,
                               ground=0.7, colliders=[{"joint": "body", "radius": 0.05,
                                                       "offset": [0, -0.1, -0.2]}]))  # fmt: skip
        outs.append(run.run(times, swing(0.9, 2.0)))
    assert outs[0].tobytes() == outs[1].tobytes()


def test_output_stays_within_joint_limits() -> None:
    from puppet.rig.skeleton import JointKind, JointSpec
    from puppet.rig.skeleton import Skeleton as Sk

    lim = ((-0.1, 0.1),) * 3
    sk = Sk([
        JointSpec("root", None, (0.0, 1.0, 0.0), JointKind.FREE),
        JointSpec("body", "root"),
        JointSpec("b0", "root", (0.0, 0.0, 0.0), JointKind.BALL, limits=lim),
        JointSpec("b1", "b0", (0.0, 0.0, -0.1), JointKind.BALL, limits=lim),
        JointSpec("end", "b1", (0.0, 0.0, -0.1)),
    ])  # fmt: skip
    run = Runner(sk, stage(sk, stiffness=0.0, gravity_power=9.81, drag=0.1))
    out = run.run(ticks(2.0, 250.0), still)
    assert (out >= sk.lower - 1e-12).all() and (out <= sk.upper + 1e-12).all()
    assert np.isclose(np.abs(out[-1, 2:8]).max(), 0.1)  # it hangs on its limits

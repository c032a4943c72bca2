"""The two paths of the dynamics stage move a rig the same: numpy over all chains at once
(the pure build's), and plain floats one particle at a time (the compiled build's,
``puppet.dynamics.kernel`` with the subtree FK), run here from source."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.dynamics.config import ChainSpec, ColliderSpec, DynamicsSection
from puppet.dynamics.stage import DynamicsStage
from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.rig.skeleton import JointKind, JointSpec

_ORDERS = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")


def _unit(rng: np.random.Generator) -> tuple[float, float, float]:
    v = rng.normal(size=3)
    v /= np.linalg.norm(v)
    return (float(v[0]), float(v[1]), float(v[2]))


def random_rig(rng: np.random.Generator) -> tuple[Skeleton, DynamicsSection]:
    """A free root, a few animated body joints carrying colliders, and one to three
    chains of ball and hinge joints (limits wide or tight) hanging from them or from an
    earlier chain, at one or two sub-step rates, some following their parents as VRM
    spring bones do, some with an unsimulated joint below their tip."""
    joints = [JointSpec("root", None, (0.0, 1.0, 0.0), JointKind.FREE)]
    bodies = ["root"]
    for b in range(int(rng.integers(1, 4))):
        offset = tuple(float(v) for v in rng.uniform(-0.15, 0.15, 3))
        joints.append(JointSpec(f"body{b}", "root", offset, JointKind.BALL))  # type: ignore[arg-type]
        bodies.append(f"body{b}")
    colliders = []
    for k in range(int(rng.integers(0, 4))):
        capsule = bool(rng.random() < 0.5)
        offset = tuple(float(v) for v in rng.uniform(-0.1, 0.1, 3))
        tail = tuple(float(v) for v in rng.uniform(-0.2, 0.2, 3)) if capsule else None
        colliders.append(
            ColliderSpec(str(rng.choice(bodies)), float(rng.uniform(0.02, 0.08)),
                         "capsule" if capsule else "sphere", offset, tail)  # type: ignore[arg-type]
        )  # fmt: skip
        del k
    chains = []
    hangers = list(bodies)  # where a chain may hang from
    for c in range(int(rng.integers(1, 4))):
        parent = str(rng.choice(hangers))
        step = 0.05 * np.array(_unit(rng))
        for n in range(int(rng.integers(1, 6))):
            name = f"c{c}_{n}"
            offset = tuple(float(v) for v in step) if n else (0.0, 0.0, 0.0)
            tight = rng.random() < 0.3
            if rng.random() < 0.25:
                limits = ((-0.3, 0.4),) if tight else ()
                joints.append(JointSpec(name, parent, offset, JointKind.HINGE, _unit(rng),  # type: ignore[arg-type]
                                        limits=limits))  # fmt: skip
            else:
                limits = ((-0.3, 0.4),) * 3 if tight else ()
                order = str(rng.choice(_ORDERS))
                joints.append(JointSpec(name, parent, offset, JointKind.BALL, order=order,  # type: ignore[arg-type]
                                        limits=limits))  # fmt: skip
            hangers.append(name)
            parent = name
        joints.append(JointSpec(f"c{c}_end", parent, tuple(float(v) for v in step)))  # type: ignore[arg-type]
        hangers.append(f"c{c}_end")
        if rng.random() < 0.3:  # a prop riding on the tip
            joints.append(JointSpec(f"c{c}_prop", f"c{c}_end", (0.0, 0.02, 0.0), JointKind.HINGE))
        hits = tuple(col for col in colliders if rng.random() < 0.7)
        chains.append(
            ChainSpec(
                f"c{c}", f"c{c}_0", f"c{c}_end",
                stiffness=float(rng.uniform(0.0, 30.0)), drag=float(rng.uniform(0.0, 0.5)),
                mass=float(rng.uniform(0.02, 0.2)), gravity_power=float(rng.uniform(0.0, 9.81)),
                gravity_dir=_unit(rng), radius=0.02,
                ground=0.8 if rng.random() < 0.5 else None,
                substep_hz=float(rng.choice([1000.0, 240.0])),
                follow_parent=bool(rng.random() < 0.4), colliders=hits,
            )
        )  # fmt: skip
    return Skeleton(joints), DynamicsSection(tuple(chains))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), loop_hz=st.sampled_from([250.0, 333.0, 1000.0]))
def test_plain_path_moves_the_rig_as_the_numpy_path(seed: int, loop_hz: float) -> None:
    rng = np.random.default_rng(seed)
    sk, section = random_rig(rng)
    stages = [DynamicsStage(section, sk, plain=False), DynamicsStage(section, sk, plain=True)]
    poses = [Pose(sk), Pose(sk)]
    fk = ForwardKinematics(sk)
    phase = rng.uniform(0.0, 2.0 * math.pi, sk.n_dofs)
    amp = rng.uniform(0.0, 0.5, sk.n_dofs)
    jump = int(rng.integers(5, 40))  # the root teleports at this tick (past 25: never)
    # swinging chains are chaotic: the two paths' rounding differences (1e-16) grow to
    # about 1e-9 in 25 ticks, far below what any difference in the model gives
    for tick in range(25):
        t = tick / loop_hz
        animated = amp * np.sin(8.0 * t + phase)
        animated[sk.dof_index["root.tx"]] += 5.0 if tick >= jump else 0.0
        for dyn, pose in zip(stages, poses, strict=True):
            pose.q[:] = animated
            dyn.restore(pose.q)
            sk.clamp(pose.q)
            fk.compute(pose)
            dyn.step(t, pose)
        np.testing.assert_allclose(poses[1].world, poses[0].world, rtol=0, atol=1e-7)
        np.testing.assert_allclose(poses[1].q, poses[0].q, rtol=0, atol=1e-6)
        assert np.all(poses[1].q >= sk.lower) and np.all(poses[1].q <= sk.upper)
    assert stages[1].kernels[0].steps == stages[0].groups[0].sim.steps
    for g in range(len(stages[0].groups)):  # the state each path reports
        for ours, numpy_path in zip(stages[1].particles(g), stages[0].particles(g), strict=True):
            np.testing.assert_allclose(ours, numpy_path, rtol=0, atol=1e-7)

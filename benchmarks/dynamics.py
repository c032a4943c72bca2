"""Secondary-motion benchmark: 40 spring joints and 10 colliders.

Keys (``puppet bench dynamics --json``; targets in ``benchmarks/dynamics_targets.json``):

* ``dynamics_us_per_tick`` — one loop tick of the dynamics stage at 250 Hz
  (the demo's rate: 4 sub-steps at 1 kHz), the FK pass it adds included: four
  chains of ten swinging ball joints hanging from a moving free root, every
  chain against 10 colliders (5 spheres, 5 capsules). Target ≤ 50 µs.
* ``dynamics_us_per_tick_1khz`` — the same at a 1 kHz loop (one sub-step a tick).
* ``dynamics_us_per_substep`` — (250 Hz tick − 1 kHz tick) / 3: what one more
  sub-step costs; the rest of a tick is reading the pose and writing the joints.
* ``dynamics_us_per_tick_vrm`` — the 250 Hz tick with the chains as a VRM's
  spring bones are read (``follow_parent``: each bone's pull turned by its
  parent, tails placed head first, one bone at a time; 240 Hz sub-steps, one
  a tick).
* ``dynamics_compiled`` — 1 when the stage ran its plain-float path compiled (the
  ``PUPPET_COMPILE=1`` build, ``puppet/dynamics/kernel.py``), 0 when it ran the numpy
  path from source (the pure build). The target is the compiled build's; when
  compiled, ``dynamics_us_per_tick_pure`` is the same tick in a child process on the
  pure build (``PUPPET_PURE=1``), and ``dynamics_compiled_speedup`` pure / compiled.
* ``dynamics_python_ref_us`` — ``core``'s fixed pure-Python workload timed in
  this run (the lower of before and after), and ``dynamics_tick_per_ref`` —
  ``dynamics_us_per_tick`` divided by it: comparable across runs on a machine
  whose load swings.
"""

from __future__ import annotations

import math
import time

import numpy as np

from puppet.benchmarks.core import python_reference_us
from puppet.character.rig import VRM_SUBSTEP_HZ
from puppet.dynamics.config import ChainSpec, ColliderSpec, DynamicsSection
from puppet.dynamics.stage import DynamicsStage
from puppet.rig import ForwardKinematics, Pose, Skeleton
from puppet.rig.skeleton import JointKind, JointSpec

CHAINS, LINKS, COLLIDERS = 4, 10, 10


def rig(follow_parent: bool = False) -> tuple[Skeleton, DynamicsSection]:
    joints = [JointSpec("root", None, (0.0, 1.0, 0.0), JointKind.FREE)]
    for b in range(COLLIDERS):
        joints.append(
            JointSpec(f"body{b}", "root", (0.1 * math.cos(b), 0.05 * b, 0.1 * math.sin(b)))
        )
    chains = []
    colliders = tuple(
        ColliderSpec(f"body{b}", 0.05, "sphere") if b % 2 else
        ColliderSpec(f"body{b}", 0.04, "capsule", (0.0, 0.0, 0.0), (0.0, -0.2, 0.0))
        for b in range(COLLIDERS)
    )  # fmt: skip
    for c in range(CHAINS):
        angle = 2.0 * math.pi * c / CHAINS
        step = (0.05 * math.cos(angle), -0.01, 0.05 * math.sin(angle))
        parent = "root"
        for k in range(LINKS):
            name = f"c{c}_{k}"
            joints.append(JointSpec(name, parent, step if k else (0.0, 0.0, 0.0), JointKind.BALL))
            parent = name
        joints.append(JointSpec(f"c{c}_end", parent, step))
        chains.append(
            ChainSpec(f"c{c}", f"c{c}_0", f"c{c}_end", gravity_power=9.81, ground=0.5,
                      colliders=colliders, follow_parent=follow_parent,
                      substep_hz=VRM_SUBSTEP_HZ if follow_parent else 1000.0)
        )  # fmt: skip
    return Skeleton(joints), DynamicsSection(tuple(chains))


def us_per_tick(loop_hz: float, seconds: float, follow_parent: bool = False) -> float:
    sk, section = rig(follow_parent)
    dyn = DynamicsStage(section, sk)
    pose, fk = Pose(sk), ForwardKinematics(sk)
    q = pose.q
    ry, tx = sk.dof_index["root.y"], sk.dof_index["root.tx"]
    n = int(seconds * loop_hz)
    times = np.zeros(n)
    for i in range(n):
        t = i / loop_hz
        q[ry] = 0.8 * math.sin(2.0 * math.pi * t)
        q[tx] = 0.1 * math.sin(3.0 * t)
        dyn.restore(q)
        fk.compute(pose)
        t0 = time.perf_counter()
        dyn.step(t, pose)  # its FK included
        times[i] = time.perf_counter() - t0
    return float(np.median(times[n // 10 :]) * 1e6)


def pure_us_per_tick(seconds: float) -> float | None:
    """:func:`us_per_tick` at 250 Hz in a child process on the pure build; None when
    this process runs the pure build itself."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    from puppet import compiled
    from puppet.dynamics import kernel

    if not compiled.is_compiled(kernel):
        return None
    code = f"from benchmarks.dynamics import us_per_tick as u; print(u(250.0, {seconds}))"
    out = subprocess.run(
        [sys.executable, "-c", code], env={**os.environ, compiled.PURE_ENV: "1"},
        capture_output=True, text=True, check=True, cwd=Path(__file__).resolve().parents[1],
    )  # fmt: skip
    return float(out.stdout.strip().splitlines()[-1])


def run(quick: bool = False) -> dict[str, float | int]:
    from puppet import compiled
    from puppet.dynamics import kernel

    seconds = 1.0 if quick else 4.0
    ref = python_reference_us()
    tick_250 = us_per_tick(250.0, seconds)
    tick_1k = us_per_tick(1000.0, seconds / 2)
    tick_vrm = us_per_tick(250.0, seconds / 2, follow_parent=True)
    pure = pure_us_per_tick(seconds / 2)
    ref = min(ref, python_reference_us())
    extra: dict[str, float | int] = {"dynamics_compiled": int(compiled.is_compiled(kernel))}
    if pure is not None:
        extra["dynamics_us_per_tick_pure"] = round(pure, 1)
        extra["dynamics_compiled_speedup"] = round(pure / tick_250, 2)
    return {
        "dynamics_us_per_tick": round(tick_250, 1),
        "dynamics_us_per_tick_1khz": round(tick_1k, 1),
        "dynamics_us_per_substep": round((tick_250 - tick_1k) / 3.0, 1),
        "dynamics_us_per_tick_vrm": round(tick_vrm, 1),
        "dynamics_spring_joints": CHAINS * LINKS,
        "dynamics_colliders": COLLIDERS,
        "dynamics_python_ref_us": round(ref, 2),
        "dynamics_tick_per_ref": round(tick_250 / ref, 3),
        **extra,
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=True), indent=1))

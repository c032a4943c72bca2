"""IK benchmarks, each problem also solved by ikpy (the Python peer) in the same run.

Keys (``puppet bench ik --json``), all microseconds per solve unless noted:

* ``ik_two_bone_us`` — the analytic two-bone solve on points
  (:func:`puppet.ik.solve_two_bone`); ``ik_two_bone_rig_us`` — the same
  solved into joint angles on a ball–hinge arm (:class:`TwoBoneChain`);
  ``ik_two_bone_ikpy_us`` — ikpy on that arm (4 revolute dofs). Target ≤ 2 µs.
* ``ik_fabrik10_warm_us`` — FABRIK, 10 bones, warm-started, target moving
  1 mm per tick, tolerance 0.1 mm; ``ik_fabrik10_warm_ikpy_us`` — ikpy on a
  10-link chain along the same path, warm-started too. Target ≤ 15 µs.
  ``ik_fabrik10_warm_passes`` — mean FABRIK passes per solve there (the
  predictor's work: 2.0 without it); ``ik_fabrik10_warm_nopredict_passes`` —
  the same solves with ``predict`` off.
* ``ik_dls10_us`` — damped least squares on a 10-dof chain (alternating
  hinges), same path, warm; ``ik_dls10_ikpy_us`` — ikpy on the same chain.
  Target ≤ 150 µs.
* ``rig_full_tick_us_p50`` / ``_p99`` — one :class:`puppet.pipeline.Pipeline`
  step of a 40-joint rig: 4 two-bone limbs, a 6-bone FABRIK spine, a head
  look-at, 90 filtered channels (18 of them driving IK goals), FK of all 40
  joints; ``rig_ik_stage_us_p50`` — the IK stage of those steps alone
  (``pipeline.times.ik``). ``rig_full_tick_ikpy_us`` — ikpy solving the same 5 chains once
  (no mapping, no FK). Target ≤ 300 µs at p50.
* ``*_ikpy_speedup`` — ikpy time / ours (two-bone: against the rig version).
  Target ≥ 100.
* ``ik_compiled`` — 1 when the tick's modules ran compiled (mypyc, see
  ``puppet/compiled.py``), 0 when pure Python. When compiled,
  ``rig_full_tick_pure_us_p50`` / ``rig_ik_stage_pure_us_p50`` are the same
  ticks from source (a child process under ``PUPPET_PURE=1``, right after) and
  ``rig_full_tick_compiled_speedup`` is pure / compiled.
* ``ik_python_ref_us`` — the fixed pure-Python workload of ``core``'s
  ``python_ref_us``, timed in this run: the absolute figures above scale with
  it on a loaded or slow machine; the speed-ups do not. It is the lower of a
  measurement before and one after the problems.
* ``ik_fabrik10_warm_per_ref``, ``ik_two_bone_rig_per_ref``,
  ``rig_full_tick_per_ref`` — those figures divided by ``ik_python_ref_us``:
  comparable across runs on a machine whose load swings.
"""

from __future__ import annotations

import math
import time
import timeit
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from puppet.ik import DlsGoal, DlsSolver, Fabrik, RigKinematics, TwoBoneChain, solve_two_bone
from puppet.rig.skeleton import JointKind, JointSpec, Skeleton

Vec = tuple[float, float, float]


def _per_call_us(fn: Callable[[int], object], n: int, repeat: int = 3) -> float:
    """Best of ``repeat`` runs of ``fn(0..n-1)``, in µs per call (loop included)."""
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for k in range(n):
            fn(k)
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def _circle(k: int, radius: float = 0.3, height: float = 0.6, step: float = 0.0033) -> Vec:
    """A target moving about 1 mm per call along a circle."""
    a = k * step
    return (radius * math.cos(a), height, radius * math.sin(a) + 0.1)


# -- ikpy peers ---------------------------------------------------------------


def _ikpy_chain(links: Sequence[tuple[Vec, Vec | None]]) -> Any:
    """An ikpy chain from (origin translation, rotation axis or None for fixed) pairs."""
    from ikpy.chain import Chain
    from ikpy.link import OriginLink, URDFLink

    made: list[Any] = [OriginLink()]
    mask = [False]
    for i, (offset, axis) in enumerate(links):
        if axis is None:
            made.append(URDFLink(f"l{i}", np.array(offset), np.zeros(3), joint_type="fixed"))
            mask.append(False)
        else:
            made.append(URDFLink(f"l{i}", np.array(offset), np.zeros(3), rotation=np.array(axis)))
            mask.append(True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return Chain(made, active_links_mask=mask)


def _ikpy_solve_us(chain: Any, targets: Sequence[Vec]) -> float:
    """Mean µs per warm-started ikpy solve along ``targets``."""
    q = np.zeros(len(chain.links))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain.inverse_kinematics(list(targets[0]), initial_position=q)
        t0 = time.perf_counter()
        for t in targets:
            q = chain.inverse_kinematics(list(t), initial_position=q)
        return (time.perf_counter() - t0) / len(targets) * 1e6


X: Vec = (1.0, 0.0, 0.0)
Y: Vec = (0.0, 1.0, 0.0)
Z: Vec = (0.0, 0.0, 1.0)


def _arm_links() -> list[tuple[Vec, Vec | None]]:
    # shoulder ball (z, x, y), elbow hinge about −y, wrist 0.25 m on.
    return [((0.0, 0.0, 0.0), Z), ((0.0, 0.0, 0.0), X), ((0.0, 0.0, 0.0), Y),
            ((0.28, 0.0, 0.0), (0.0, -1.0, 0.0)), ((0.25, 0.0, 0.0), None)]  # fmt: skip


def _snake_links(n: int = 10) -> list[tuple[Vec, Vec | None]]:
    links: list[tuple[Vec, Vec | None]] = [
        ((0.0, 0.1 if i else 0.0, 0.0), Z if i % 2 == 0 else X) for i in range(n)
    ]
    return [*links, ((0.0, 0.1, 0.0), None)]


# -- our problems -----------------------------------------------------------------


def _arm_skeleton() -> Skeleton:
    return Skeleton([
        JointSpec("base", None),
        JointSpec("shoulder", "base", kind=JointKind.BALL),
        JointSpec("elbow", "shoulder", (0.28, 0.0, 0.0), JointKind.HINGE, axis=(0.0, -1.0, 0.0),
                  limits=((0.0, math.radians(150.0)),)),
        JointSpec("wrist", "elbow", (0.25, 0.0, 0.0)),
    ])  # fmt: skip


def _snake_skeleton(n: int = 10) -> Skeleton:
    joints = [JointSpec("base", None)]
    for i, (offset, axis) in enumerate(_snake_links(n)):
        parent = joints[-1].name
        if axis is None:
            joints.append(JointSpec("tip", parent, offset))
        else:
            joints.append(JointSpec(f"j{i}", parent, offset, JointKind.HINGE, axis=axis,
                                    limits=((-math.pi / 2, math.pi / 2),)))  # fmt: skip
    return Skeleton(joints)


def _arm_targets(n: int) -> list[Vec]:
    return [
        (
            0.3 + 0.1 * math.cos(k * 0.01),
            0.1 * math.sin(k * 0.013),
            0.2 + 0.05 * math.sin(k * 0.007),
        )
        for k in range(n)
    ]


def bench_two_bone(n: int, n_ikpy: int) -> dict[str, float]:
    targets = _arm_targets(n)
    pole = (0.0, -1.0, -0.3)
    root = (0.0, 0.0, 0.0)
    bare = _per_call_us(lambda k: solve_two_bone(root, 0.28, 0.25, targets[k], pole, 0.01), n)
    sk = _arm_skeleton()
    kin = RigKinematics(sk)
    kin.begin([float(v) for v in sk.rest_q])
    chain = TwoBoneChain(kin, 1, 2, 3, soft=0.01)
    rig = _per_call_us(lambda k: chain.solve(targets[k]), n)
    peer = _ikpy_solve_us(_ikpy_chain(_arm_links()), targets[:n_ikpy])
    return {
        "ik_two_bone_us": round(bare, 3),
        "ik_two_bone_rig_us": round(rig, 2),
        "ik_two_bone_ikpy_us": round(peer, 1),
        "ik_two_bone_ikpy_speedup": round(peer / rig, 1),
    }


def bench_fabrik(n: int, n_ikpy: int) -> dict[str, float]:
    targets = [_circle(k) for k in range(n)]
    fab = Fabrik([(0.0, 0.1 * i, 0.0) for i in range(11)], tolerance=1e-4)
    for t in targets[:50]:  # settle onto the path: "warm" is the steady state
        fab.solve(t)
    ours = _per_call_us(lambda k: fab.solve(targets[k]), n, repeat=1)
    passes = {}
    for predict in (True, False):
        f = Fabrik([(0.0, 0.1 * i, 0.0) for i in range(11)], tolerance=1e-4, predict=predict)
        for t in targets[:50]:
            f.solve(t)
        path = targets[50 : 50 + 2000]
        total = 0
        for t in path:
            f.solve(t)
            total += f.iterations
        passes[predict] = total / len(path)
    peer = _ikpy_solve_us(_ikpy_chain(_snake_links()), targets[:n_ikpy])
    return {
        "ik_fabrik10_warm_us": round(ours, 2),
        "ik_fabrik10_warm_passes": round(passes[True], 3),
        "ik_fabrik10_warm_nopredict_passes": round(passes[False], 3),
        "ik_fabrik10_warm_ikpy_us": round(peer, 1),
        "ik_fabrik10_warm_ikpy_speedup": round(peer / ours, 1),
    }


def bench_dls(n: int, n_ikpy: int) -> dict[str, float]:
    targets = [_circle(k) for k in range(n)]
    sk = _snake_skeleton()
    kin = RigKinematics(sk)
    kin.begin([float(v) for v in sk.rest_q])
    goal = DlsGoal(sk.index["tip"])
    dls = DlsSolver(kin, list(range(sk.n_joints)), [goal], tolerance=1e-4, max_iterations=20)

    def solve(k: int) -> bool:
        goal.position = targets[k]
        return dls.solve()

    for k in range(50):
        solve(k)
    ours = _per_call_us(solve, n, repeat=1)
    peer = _ikpy_solve_us(_ikpy_chain(_snake_links()), targets[:n_ikpy])
    return {
        "ik_dls10_us": round(ours, 1),
        "ik_dls10_ikpy_us": round(peer, 1),
        "ik_dls10_ikpy_speedup": round(peer / ours, 1),
    }


# -- the full rig --------------------------------------------------------------


def full_rig_config(n_joints: int = 40, n_channels: int = 90) -> dict[str, Any]:
    """40 joints: pelvis, 6-bone spine, head, 4 limbs, fingers; [ik] and 90 bindings."""
    lim = [[-60, 60]] * 3
    joints: list[dict[str, Any]] = [{"name": "pelvis", "kind": "ball", "offset": [0, 1.0, 0]}]
    parent = "pelvis"
    for i in range(7):
        joints.append({"name": f"s{i}", "parent": parent, "kind": "ball",
                       "offset": [0, 0.08, 0], "limits": [[-20, 20]] * 3})  # fmt: skip
        parent = f"s{i}"
    joints.append({"name": "head", "parent": "s6", "kind": "ball", "offset": [0, 0.1, 0],
                   "limits": lim})  # fmt: skip
    limbs = {"arm_l": ("s5", [0.2, 0.0, 0.0], [0.28, 0, 0], [0.25, 0, 0], [0, -1, 0]),
             "arm_r": ("s5", [-0.2, 0.0, 0.0], [-0.28, 0, 0], [-0.25, 0, 0], [0, 1, 0]),
             "leg_l": ("pelvis", [0.1, -0.05, 0], [0, -0.42, 0], [0, -0.4, 0], [1, 0, 0]),
             "leg_r": ("pelvis", [-0.1, -0.05, 0], [0, -0.42, 0], [0, -0.4, 0], [1, 0, 0])}  # fmt: skip
    for name, (at, root_off, mid_off, tip_off, axis) in limbs.items():
        joints += [
            {"name": f"{name}_a", "parent": at, "kind": "ball", "offset": root_off,
             "limits": [[-120, 120]] * 3},
            {"name": f"{name}_b", "parent": f"{name}_a", "kind": "hinge", "axis": axis,
             "offset": mid_off, "limits": [[0, 150]]},
            {"name": f"{name}_c", "parent": f"{name}_b", "kind": "ball", "offset": tip_off,
             "limits": lim},
        ]  # fmt: skip
    k = 0
    while len(joints) < n_joints:  # fingers: two hinges each, on the hands
        hand = "arm_l_c" if k % 2 == 0 else "arm_r_c"
        f0 = f"finger{k}_0"
        joints.append({"name": f0, "parent": hand, "kind": "hinge", "axis": [0, 0, 1],
                       "offset": [0.05, 0, 0.01 * k], "limits": [[0, 90]]})  # fmt: skip
        if len(joints) < n_joints:
            joints.append({"name": f"finger{k}_1", "parent": f0, "kind": "hinge", "axis": [0, 0, 1],
                           "offset": [0.03, 0, 0], "limits": [[0, 90]]})  # fmt: skip
        k += 1
    goals: list[dict[str, Any]] = [
        {"name": n, "joint": f"{n}_c", "space": "pelvis" if n.startswith("leg") else "s5"}
        for n in limbs
    ]
    goals += [{"name": "chest", "joint": "s6"},
              {"name": "look", "joint": "head", "rest": [0.0, 1.66, 1.0]}]  # fmt: skip
    chains: list[dict[str, Any]] = [
        {"name": f"{n}_ik", "solver": "two_bone", "root": f"{n}_a", "tip": f"{n}_c", "goal": n,
         "soft": 0.02}
        for n in limbs
    ]  # fmt: skip
    chains.append({"name": "spine", "solver": "fabrik", "root": "s0", "tip": "s6", "goal": "chest",
                   "tolerance": 1e-3, "iterations": 10})  # fmt: skip
    ik = {
        "budget_us": 1000.0,
        "goals": goals,
        "chains": chains,
        "constraints": [{"kind": "look_at", "name": "gaze", "joint": "head", "goal": "look",
                         "max_angle_deg": 60.0}],
    }  # fmt: skip
    coords = [f"ik.{g['name']}.{a}" for g in goals for a in "xyz"]
    fingers = [j["name"] for j in joints if j["name"].startswith("finger")]
    targets = coords + [fingers[c % len(fingers)] for c in range(n_channels - len(coords))]
    kinds = ["one_euro", "ema", "slew", "spring"]
    bindings = []
    for c, target in enumerate(targets):
        b: dict[str, Any] = {"target": target, "channel": f"dev/c{c}", "deadband": 0.02,
                             "smoothing": {"kind": kinds[c % 4], "max_rate": 500.0}}  # fmt: skip
        if target.startswith("ik."):
            # Hands and feet wander ±10 cm, the chest leans and crouches within reach.
            lo, hi = (-0.06, 0.0) if target == "ik.chest.y" else (-0.1, 0.1)
            b["unit"] = "m"
            b["calibrate"] = {"in_min": -1.0, "in_max": 1.0, "out_min": lo, "out_max": hi}
        else:
            b["calibrate"] = {"in_min": -1.0, "in_max": 1.0, "out_min": 0.0, "out_max": 60.0}
        bindings.append(b)
    return {
        "daemon": {"rate_hz": 1000},
        "rig": {"joints": joints},
        "ik": ik,
        "devices": [{"name": "dev", "driver": "signal",
                     "options": {"channels": [{"name": f"c{c}"} for c in range(n_channels)]}}],
        "bindings": bindings,
    }  # fmt: skip


def bench_full_tick(n: int, n_ikpy: int) -> dict[str, float]:
    from puppet.channels import ChannelTable
    from puppet.config import from_dict
    from puppet.pipeline import Pipeline
    from puppet.types import Sample

    cfg = from_dict(full_rig_config(), Path("<bench:ik-full-rig>"))
    pipe = Pipeline(cfg, ChannelTable())
    assert pipe.skeleton.n_joints == 40 and len(cfg.bindings) == 90
    names = [f"dev/c{c}" for c in range(90)]
    phase = [0.37 * c for c in range(90)]
    times: list[float] = []
    ik_times: list[float] = []
    t = time.perf_counter()
    for k in range(n + 50):
        now = t + k * 0.001
        for name, ph in zip(names, phase):  # every channel moves: goals move every tick
            pipe.channels.update(Sample(name, math.sin(0.002 * k + ph), None, now))
        t0 = time.perf_counter()
        pipe.step(now)
        if k >= 50:
            times.append(time.perf_counter() - t0)
            ik_times.append(pipe.times.ik)
    a = np.array(times) * 1e6
    # ikpy on the same five chains, once each (a "tick" of ikpy's IK alone).
    arm = _ikpy_chain(_arm_links())
    leg = _ikpy_chain([((0, 0, 0), Z), ((0, 0, 0), X), ((0, 0, 0), Y),
                       ((0, -0.42, 0), X), ((0, -0.4, 0), None)])  # fmt: skip
    spine_links: list[tuple[Vec, Vec | None]] = []
    for i in range(6):
        off: Vec = (0.0, 0.08 if i else 0.0, 0.0)
        spine_links += [(off, Z), ((0.0, 0.0, 0.0), X), ((0.0, 0.0, 0.0), Y)]
    spine = _ikpy_chain([*spine_links, ((0.0, 0.08, 0.0), None)])
    per_tick = []
    for k in range(n_ikpy):
        s = 0.02 * math.sin(0.3 * k)
        per_tick.append(
            2 * _ikpy_solve_us(arm, [(0.45 + s, -0.1, 0.15)])
            + 2 * _ikpy_solve_us(leg, [(0.0, -0.8 + s, 0.05)])
            + _ikpy_solve_us(spine, [(0.03 + s, 0.46, 0.05)])
        )
    peer = float(np.median(per_tick))
    p50 = float(np.percentile(a, 50))
    return {
        "rig_full_tick_us_p50": round(p50, 1),
        "rig_full_tick_us_p99": round(float(np.percentile(a, 99)), 1),
        "rig_ik_stage_us_p50": round(float(np.median(ik_times)) * 1e6, 1),
        "rig_full_tick_ikpy_us": round(peer, 1),
        "rig_full_tick_ikpy_speedup": round(peer / p50, 1),
    }


def bench_full_tick_pure(n: int) -> dict[str, float]:
    """:func:`bench_full_tick` in a child process running every compiled module from
    its source (``PUPPET_PURE=1``); {} when this process runs them from source too."""
    import json
    import os
    import subprocess
    import sys

    from puppet import compiled, pipeline

    if not compiled.is_compiled(pipeline):
        return {}
    code = (
        f"import json; from benchmarks.ik import bench_full_tick as b; print(json.dumps(b({n}, 1)))"
    )
    env = {**os.environ, compiled.PURE_ENV: "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True,
        cwd=Path(__file__).resolve().parents[1],
    )  # fmt: skip
    pure = json.loads(out.stdout.strip().splitlines()[-1])
    return {
        "rig_full_tick_pure_us_p50": pure["rig_full_tick_us_p50"],
        "rig_ik_stage_pure_us_p50": pure["rig_ik_stage_us_p50"],
    }


def _python_ref_us() -> float:
    """``core``'s fixed pure-Python workload, µs per run (best of five)."""
    ref = timeit.repeat("sum(i * i for i in range(1000))", number=200, repeat=5)
    return min(ref) / 200 * 1e6


def run(quick: bool = False) -> dict[str, float | int]:
    n = 2000 if quick else 20000
    n_ikpy = 5 if quick else 40
    result: dict[str, float | int] = {}
    ref_before = _python_ref_us()
    result.update(bench_two_bone(n, n_ikpy))
    result.update(bench_fabrik(n, n_ikpy))
    result.update(bench_dls(n // 4, n_ikpy))
    n_tick = 300 if quick else 3000
    result.update(bench_full_tick(n_tick, 2 if quick else 5))
    from puppet import compiled, pipeline

    result["ik_compiled"] = int(compiled.is_compiled(pipeline))
    pure = bench_full_tick_pure(n_tick)
    if pure:
        result.update(pure)
        result["rig_full_tick_compiled_speedup"] = round(
            pure["rig_full_tick_pure_us_p50"] / result["rig_full_tick_us_p50"], 2
        )
    ref = min(ref_before, _python_ref_us())
    result["ik_python_ref_us"] = round(ref, 2)
    for key in ("ik_fabrik10_warm", "ik_two_bone_rig", "rig_full_tick"):
        value = result[f"{key}_us_p50" if key == "rig_full_tick" else f"{key}_us"]
        result[f"{key}_per_ref"] = round(value / ref, 4)
    return result


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--quick" in sys.argv), indent=1))

"""Retargeting benchmark: a 60-bone Mixamo clip onto a rig with other names, sizes, pose and axes.

Keys (``puppet bench retarget --json``):

* ``retarget_frames_per_s`` — frames per second of :meth:`Retargeter.run`
  (source FK, the world-space transfer, the target's dofs, root translation),
  best of several runs over a 3000-frame clip: the bundled Mixamo capture
  (``puppet/data/bvh/freebvh-sample.bvh``, 55 bones) with a 5-bone tail, 60
  moving bones, onto the same skeleton renamed, 1.2× the size, in an A-pose,
  every ball in XYZ order (54 bones mapped). Target ≥ 10,000 frames/s
  (``retarget_target_frames_per_s``).
* ``retarget_cpu_frames_per_s`` — the same per second of this process's CPU
  time: what a core gives when the machine is shared (wall time then counts
  the waits for the CPU too).
* ``retarget_z_up_frames_per_s`` — the same clip onto the target turned Z up
  (every rest offset +90° about x, detected): the turn between the worlds on top.
* ``retarget_bones`` / ``retarget_mapped_bones`` — the skeleton's moving bones, the pairs.
* ``retarget_setup_ms`` — building the :class:`Retargeter` (rest alignment, plan).
* ``retarget_contacts_frames_per_s`` — the same clip with ``--keep-contacts``
  (contact detection and the two-bone IK on the feet) on top.
* ``retarget_python_ref_us`` — ``core``'s fixed pure-Python workload timed in
  this run, and ``retarget_frames_per_s_x_ref`` — frames/s times it: comparable
  across runs on a machine whose load swings.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from puppet.benchmarks.core import python_reference_us
from puppet.io import bvh
from puppet.rig.skeleton import JointKind, JointSpec, Skeleton
from puppet.take.bonemaps import detect_preset
from puppet.take.retarget import Retargeter

CLIP = Path(__file__).resolve().parents[1] / "puppet" / "data" / "bvh" / "freebvh-sample.bvh"
FRAMES = 3000
TAIL = 5
TARGET_FRAMES_PER_S = 10_000


def source() -> tuple[Skeleton, np.ndarray, np.ndarray]:
    """The Mixamo capture with a tail (60 moving bones), its frames tiled to FRAMES."""
    sk, q, times = bvh.clip_to_rig(bvh.read_bvh(CLIP), 0.01)
    joints = list(sk.joints)
    parent = "mixamorig:Hips"
    for k in range(TAIL):
        name = f"mixamorig:Tail{k}"
        joints.append(JointSpec(name, parent, (0.0, -0.02, -0.08), JointKind.BALL))
        parent = name
    tailed = Skeleton(joints)
    qt = np.zeros((FRAMES, tailed.n_dofs))
    reps = np.resize(np.arange(len(q)), FRAMES)
    for d, name in enumerate(sk.dof_names):
        qt[:, tailed.dof_index[name]] = q[reps, d]
    for k in range(TAIL):  # the tail swings
        qt[:, tailed.dof_index[f"mixamorig:Tail{k}.y"]] = 0.3 * np.sin(np.arange(FRAMES) * 0.1 + k)
    dt = float(times[1] - times[0]) if len(times) > 1 else 1 / 30
    return tailed, qt, np.arange(FRAMES) * dt


def target(sk: Skeleton) -> Skeleton:
    """Renamed ("rig:"), 1.2× the size, arms lowered 45° (A-pose), every ball XYZ."""
    below: dict[str, float] = {}
    for j in sk.joints:  # parents first: which arm each joint hangs from
        if j.parent in ("mixamorig:LeftArm", "mixamorig:RightArm"):
            below[j.name] = -1.0 if j.parent.startswith("mixamorig:Left") else 1.0
        elif j.parent in below:
            below[j.name] = below[j.parent]
    joints = []
    for j in sk.joints:
        x, y, z = (1.2 * v for v in j.offset)
        if j.name in below:
            a = below[j.name] * math.radians(45.0)
            x, y = x * math.cos(a) - y * math.sin(a), x * math.sin(a) + y * math.cos(a)
        rename = "rig:" + j.name.removeprefix("mixamorig:")
        parent = None if j.parent is None else "rig:" + j.parent.removeprefix("mixamorig:")
        order = "xyz" if j.kind in (JointKind.BALL, JointKind.FREE) else j.order
        joints.append(
            dataclasses.replace(j, name=rename, parent=parent, offset=(x, y, z), order=order)
        )
    return Skeleton(joints)


def z_up(sk: Skeleton) -> Skeleton:
    """The skeleton as a Z-up exporter writes it: every rest offset turned +90° about x."""
    return Skeleton(
        [dataclasses.replace(j, offset=(j.offset[0], -j.offset[2], j.offset[1])) for j in sk.joints]
    )


def _best_s(fn: Any, repeat: int, clock: Any = time.perf_counter) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = clock()
        fn()
        best = min(best, clock() - t0)
    return best


def run(quick: bool = False) -> dict[str, float | int]:
    from puppet.take.retarget_contacts import keep_contacts

    ref = python_reference_us()
    src, q, times = source()
    tgt = target(src)
    s_map, t_map = detect_preset(src.names)[1], detect_preset(tgt.names)[1]
    t0 = time.perf_counter()
    r = Retargeter(src, tgt, s_map, t_map)
    setup_ms = (time.perf_counter() - t0) * 1e3
    repeat = 3 if quick else 7
    plain = _best_s(lambda: r.run(q), repeat)
    cpu = _best_s(lambda: r.run(q), repeat, time.process_time)
    contacts = _best_s(lambda: keep_contacts(r, r.run(q), q, times), 1 if quick else 3)
    r_z = Retargeter(src, z_up(tgt), s_map, t_map)
    other_up = _best_s(lambda: r_z.run(q), repeat)
    ref = min(ref, python_reference_us())
    moving = sum(1 for j in src.joints if j.kind is not JointKind.FIXED)
    fps = FRAMES / plain
    return {
        "retarget_frames_per_s": round(fps),
        "retarget_target_frames_per_s": TARGET_FRAMES_PER_S,
        "retarget_cpu_frames_per_s": round(FRAMES / max(cpu, 1e-9)),
        "retarget_z_up_frames_per_s": round(FRAMES / other_up),
        "retarget_bones": moving,
        "retarget_mapped_bones": len(r.pairs),
        "retarget_setup_ms": round(setup_ms, 2),
        "retarget_contacts_frames_per_s": round(FRAMES / contacts),
        "retarget_python_ref_us": round(ref, 2),
        "retarget_frames_per_s_x_ref": round(fps * ref),
    }


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=True), indent=1))

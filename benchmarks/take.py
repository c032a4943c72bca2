"""Take benchmarks: sustained recording and key reduction.

Keys (``puppet bench take --json``):

* ``record_samples_per_s`` — raw samples written per second while 1 kHz ×
  100 channels are offered (read back from the finished take), with 250 Hz
  ticks of a 20-dof rig alongside; ``record_offered_samples_per_s`` is what
  was offered, so the ratio of the two is the fraction kept (1.0 = all).
* ``record_drops`` — queue drops (must be 0).
* ``record_cpu_share`` — process CPU time / wall time during the run (one
  core = 1.0), synthetic producer included.
* ``reduce_ratio_30hz`` / ``reduce_max_err_deg_30hz`` / ``reduce_rms_err_deg_30hz``
  — samples : keys on the 30 Hz motion-capture clips bundled in puppet/data/bvh at
  0.1° (positions 1 mm), the error being each joint's rotation angle (the
  quaternion distance of a ball joint's orientation). Target ≥ 10:1 at ≤ 0.1°.
* ``reduce_ratio_30hz_dof_bound`` — the same clips, same run, bounding each
  Euler dof on its own instead (a weaker bound: three dofs' errors add up).
* ``reduce_max_err_mm_30hz`` — the same reduction's worst world joint position
  error (FK of recorded and reduced joints), millimetres.
* ``reduce_samples_per_s`` — reduction throughput on those clips.
* ``reduce_ratio_120hz`` / ``reduce_max_err_deg_120hz`` / ``reduce_max_err_mm_120hz``
  — the same at 0.1° on a take recorded at a 120 Hz loop from the built-in
  demo's mock devices (``puppet run --headless --rate 120 --record``: real
  device timing and sensor noise, not an upsampled clip). Target ≥ 15:1.
* ``take_merge_s`` — ``puppet take merge`` of a fixed synthetic show
  (benchmarks/show_takes.py: the stage and two stations, 15 s, pad 120 Hz and
  waldo 250 Hz, 100 Hz ticks), the three takes in, one out, finished on disk;
  ``take_merge_messages_per_s`` is the input messages over that time;
  ``take_resolve_merged_s`` re-solves the merged take (``puppet take resolve``).
* ``fill_gap_max_err_deg`` — gaps of 1–5 frames (at most 1/6 s) cut at random
  (seeded) from every joint of the 30 Hz mocapbank clip, filled by ``take
  fill``'s splines: the worst joint rotation angle from the recorded one.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from puppet.clock import MonotonicClock
from puppet.rig import ForwardKinematics, JointKind, JointSpec, Pose, Skeleton
from puppet.sink import SinkContext, Tick
from puppet.take.config import RecordSection
from puppet.take.reader import read_take
from puppet.take.recorder import RecorderSink
from puppet.types import Sample

BVH_DIR = Path(__file__).resolve().parents[1] / "puppet" / "data" / "bvh"


def _rig() -> Skeleton:
    joints = [JointSpec("j0", None, (0.0, 1.0, 0.0), JointKind.BALL)]
    joints += [
        JointSpec(f"j{i}", f"j{i - 1}", (0.0, 0.1, 0.0), JointKind.BALL) for i in range(1, 7)
    ]
    return Skeleton(joints)


def bench_record(seconds: float) -> dict[str, float | int]:
    sk = _rig()
    channels = [f"bus/{i}/position" for i in range(100)]
    taps: list[Any] = []
    ctx = SinkContext(sk, lambda: channels, [f"t{i}" for i in range(20)], None, taps.append)
    clock = MonotonicClock()
    with tempfile.TemporaryDirectory() as tmp:
        sink = RecorderSink("bench", RecordSection(dir=Path(tmp), auto_start=True), clock)
        sink.start(ctx)
        pose, fk = Pose(sk), ForwardKinematics(sk)
        fk.compute(pose)
        tick = Tick(0, 0.0, pose.q, pose.world, np.zeros(20), np.zeros(100), np.ones(100, bool))
        values = np.sin(np.arange(100) * 0.1)
        # Built ahead so the producer measures the recorder, not Sample construction.
        batches = [
            [Sample(c, float(v), k / 1000, k / 1000) for c, v in zip(channels, values)]
            for k in range(1000)
        ]
        offered = 0
        wall0, cpu0 = time.perf_counter(), time.process_time()
        start = clock.now()
        k = 0
        while (now := clock.now()) - start < seconds:
            due = int((now - start) * 1000)  # batches that should have been offered by now
            while k < due:
                t = start + k / 1000
                batch = batches[k % len(batches)]
                for tap in taps:
                    tap("bus", batch)
                offered += len(batch)
                if k % 4 == 0:
                    tick.index, tick.time = k // 4, t
                    sink.consume(tick)
                k += 1
            time.sleep(0.0005)
        sink.close()
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        take = read_take(sink.finished[0])
        written = len(take.raw.value)
        return {
            "record_samples_per_s": written / seconds,
            "record_offered_samples_per_s": offered / seconds,
            "record_drops": sink.drops,
            "record_errors": sink.errors,
            "record_cpu_share": cpu / wall,
        }


def bench_reduce(quick: bool = False) -> dict[str, float | int]:
    from puppet.take.convert import import_bvh
    from puppet.take.keys import reduce_take

    clips = sorted(BVH_DIR.glob("*.bvh")) if BVH_DIR.exists() else []
    if not clips:
        return {}
    if quick:
        clips = clips[:1]  # the smallest clip: a smoke-test figure, not the headline
    keys = samples = dof_keys = 0
    worst = worst_mm = 0.0
    sq = 0.0
    rot_samples = 0
    elapsed = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for clip in clips:
            take = read_take(import_bvh(clip, Path(tmp) / f"{clip.stem}.mcap"))
            t0 = time.perf_counter()
            red = reduce_take(take, 0.1, 0.001)
            elapsed += time.perf_counter() - t0
            dof_keys += reduce_take(take, 0.1, 0.001, error="dof").n_keys
            keys += red.n_keys
            samples += red.samples
            worst = max(worst, red.max_err_deg)  # per joint: its rotation angle
            worst_mm = max(worst_mm, red.max_err_mm)
            sq += red.rms_err_deg**2 * red.err_samples
            rot_samples += red.err_samples
    return {
        "reduce_ratio_30hz": samples / keys,
        "reduce_max_err_deg_30hz": worst,
        "reduce_rms_err_deg_30hz": float(np.sqrt(sq / max(rot_samples, 1))),
        "reduce_max_err_mm_30hz": worst_mm,
        "reduce_samples_per_s": samples / elapsed,
        "reduce_ratio_30hz_dof_bound": samples / dof_keys,
    }


def record_demo_take(directory: Path, seconds: float, rate_hz: float = 120.0) -> Path:
    """A take of the built-in demo (its mock devices) recorded at ``rate_hz``."""
    cmd = [sys.executable, "-m", "puppet", "run", "--headless", "--status", "off",
           "--rate", str(rate_hz), "--duration", str(seconds), "--record", str(directory)]  # fmt: skip
    subprocess.run(
        cmd, check=True, capture_output=True, timeout=seconds + 120, env=dict(os.environ)
    )
    (path,) = sorted(directory.glob("*.mcap"))
    return path


def bench_reduce_120hz(quick: bool = False) -> dict[str, float | int]:
    from puppet.take.keys import reduce_take

    with tempfile.TemporaryDirectory() as tmp:
        take = read_take(record_demo_take(Path(tmp), 4.0 if quick else 20.0))
        red = reduce_take(take, 0.1, 0.001)
    return {
        "reduce_ratio_120hz": red.samples / red.n_keys,
        "reduce_max_err_deg_120hz": red.max_err_deg,
        "reduce_max_err_mm_120hz": red.max_err_mm,
        "reduce_120hz_frames": len(take.times),
    }


def bench_fill() -> dict[str, float | int]:
    from puppet.take.convert import import_bvh, write_solved_take
    from puppet.take.fill import fill_take, find_gaps
    from puppet.take.keys import joint_angle_error, rotation_groups

    clip = BVH_DIR / "mocapbank-sample.bvh"
    if not clip.exists():
        return {}
    rng = np.random.default_rng(19)
    with tempfile.TemporaryDirectory() as tmp:
        take = read_take(import_bvh(clip, Path(tmp) / "clip.mcap"))
        sk = take.skeleton()
        q = take.q.copy()
        cut = 0
        for spec in sk.joints:
            cols = [take.dofs.index(d) for d, _, _ in spec.dofs() if d in take.dofs]
            for _ in range(3):
                a = int(rng.integers(3, len(q) - 8))
                n = int(rng.integers(1, 6))
                q[a : a + n, cols] = np.nan
                cut += n
        gappy = read_take(write_solved_take(Path(tmp) / "gaps.mcap", sk, take.times, q, name="g"))
        filled = fill_take(gappy, find_gaps(gappy))
    worst = 0.0
    for _joint, order, names in rotation_groups(sk, take.dofs):
        c = [take.dofs.index(n) for n in names]
        err = joint_angle_error(order, np.degrees(take.q[:, c]), np.degrees(filled[:, c]))
        worst = max(worst, float(err.max()))
    return {"fill_gap_max_err_deg": worst, "fill_gap_frames_cut": cut}


def bench_merge(seconds: float = 15.0) -> dict[str, float | int]:
    """``puppet take merge`` (and the re-solve after it) of a synthetic three-machine show."""
    from puppet.benchmarks.show_takes import show_takes
    from puppet.take.merge import merge_and_resolve
    from puppet.take.resolve import resolve_take
    from puppet.take.verify import scan_take

    with tempfile.TemporaryDirectory() as tmp:
        inputs = show_takes(Path(tmp), seconds)
        messages = sum(len(scan_take(p).messages) for p in inputs)
        merged = Path(tmp) / "merged.mcap"
        t0 = time.perf_counter()
        merge_and_resolve([str(p) for p in inputs], merged)
        merge_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        resolve_take(merged, Path(tmp) / "resolved.mcap")
        resolve_s = time.perf_counter() - t0
        written = len(scan_take(merged).messages)
    return {
        "take_merge_s": merge_s,
        "take_merge_messages_per_s": messages / merge_s,
        "take_merge_input_messages": messages,
        "take_merge_output_messages": written,
        "take_resolve_merged_s": resolve_s,
    }


def run(quick: bool = False) -> dict[str, float | int]:
    result = bench_record(1.5 if quick else 5.0)
    result.update(bench_merge())
    result.update(bench_reduce(quick))
    result.update(bench_reduce_120hz(quick))
    result.update(bench_fill())
    return result


if __name__ == "__main__":
    import json

    print(json.dumps(run(quick=True), indent=1))

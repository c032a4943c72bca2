"""Foundation benchmarks: tick cost, loop lateness, filter cost.

Keys (``puppet bench core --json``):

* ``tick_us_p50_demo`` — one pipeline step of the demo config.
* ``tick_us_p50_40j_90ch`` / ``tick_us_p99_40j_90ch`` — a 40-joint rig with
  90 filtered channels (no IK). Target ≤ 200 µs at p50.
* ``loop_lateness_us_p50_1khz`` / ``_p99_1khz`` — 10 s at 1 kHz (2 s with
  ``--quick``), empty work. Target ≤ 100 µs at p99.
* ``demo_loop_lateness_us_p99`` — the full demo daemon (every mock, pump and
  sink of ``configs/demo.toml``, no display): the loop's lateness p99, the
  median of 3 runs of 3 s (one run of 1 s with ``--quick``). It measures the GIL and CPU
  contention beside the loop, so it swings with the machine's load: read it
  beside ``loop_lateness_us_p99_1khz`` from the same run.
* ``filter_us_per_frame_90ch`` — One Euro over 90 channels, one frame.
* ``python_ref_us`` — a fixed pure-Python workload timed in the same run (the
  lower of a measurement before and one after the ticks), so figures from a
  loaded or throttled machine can be read relative to it.
* ``tick_40j_90ch_per_ref`` / ``tick_demo_per_ref`` — the tick p50 divided by
  ``python_ref_us``: comparable across runs on a machine whose load swings.
"""

from __future__ import annotations

import time
import timeit
from pathlib import Path
from typing import Any

import numpy as np

from puppet.channels import ChannelTable
from puppet.config import from_dict, load
from puppet.loop import FixedRateLoop
from puppet.mapping.smoothing import OneEuro
from puppet.pipeline import Pipeline
from puppet.types import Sample


def _percentiles(samples: list[float]) -> tuple[float, float]:
    a = np.array(samples) * 1e6
    return float(np.percentile(a, 50)), float(np.percentile(a, 99))


def _time_steps(pipe: Pipeline, n: int, feed: list[Sample]) -> list[float]:
    out = []
    t = time.perf_counter()
    for k in range(n):
        now = t + k * 0.001
        for s in feed:
            pipe.channels.update(Sample(s.channel, s.value + 0.001 * k, None, now))
        t0 = time.perf_counter()
        pipe.step(now)
        out.append(time.perf_counter() - t0)
    return out


def big_rig_config(n_joints: int = 40, n_channels: int = 90) -> dict[str, Any]:
    """A 40-joint tree (spine, arms, legs, fingers) with 90 smoothed bindings."""
    joints: list[dict[str, Any]] = [{"name": "j0", "kind": "ball"}]
    for i in range(1, n_joints):
        parent = f"j{(i - 1) // 2 if i > 6 else i - 1}"
        joints.append(
            {
                "name": f"j{i}",
                "parent": parent,
                "kind": "ball",
                "offset": [0.0, 0.1, 0.02],
                "limits": [[-90, 90]] * 3,
            }
        )
    dofs = [f"j{i}.{a}" for i in range(n_joints) for a in "zxy"]
    bindings = []
    kinds = ["one_euro", "ema", "slew", "spring"]
    for c in range(n_channels):
        bindings.append(
            {
                "target": dofs[c % len(dofs)],
                "channel": f"dev/c{c}",
                "deadband": 0.02,
                "calibrate": {"in_min": -1.0, "in_max": 1.0, "out_min": -45.0, "out_max": 45.0},
                "curve": {"kind": "expo", "amount": 0.3},
                "smoothing": {"kind": kinds[c % 4], "max_rate": 500.0},
            }
        )
    return {
        "daemon": {"rate_hz": 1000},
        "rig": {"joints": joints},
        "devices": [
            {
                "name": "dev",
                "driver": "signal",
                "options": {"channels": [{"name": f"c{c}"} for c in range(n_channels)]},
            }
        ],
        "bindings": bindings,
    }


def python_reference_us() -> float:
    return min(timeit.repeat("sum(i * i for i in range(1000))", number=200, repeat=5)) / 200 * 1e6


def demo_loop_lateness_us_p99(seconds: float, runs: int = 3) -> float:
    """Median over ``runs`` daemon runs of the demo of the loop's lateness p99."""
    from puppet.daemon import Daemon

    p99s = [float(Daemon(load()).run(seconds)["loop"]["lateness_us_p99"]) for _ in range(runs)]
    return float(np.median(p99s))


def run(quick: bool = False) -> dict[str, float | int]:
    n = 500 if quick else 5000
    ref_before = python_reference_us()
    result: dict[str, float | int] = {}

    demo = Pipeline(load(), ChannelTable())
    feed = [Sample(f"sig/{c.name}", 0.1, None, 0.0) for c in load().devices[0].options.channels]
    result["tick_us_p50_demo"] = round(_percentiles(_time_steps(demo, n, feed))[0], 1)

    cfg = from_dict(big_rig_config(), Path("<bench:40j_90ch>"))
    big = Pipeline(cfg, ChannelTable())
    feed = [Sample(f"dev/c{c}", 0.2, None, 0.0) for c in range(90)]
    p50, p99 = _percentiles(_time_steps(big, n, feed))
    result["tick_us_p50_40j_90ch"] = round(p50, 1)
    result["tick_us_p99_40j_90ch"] = round(p99, 1)
    ref = min(ref_before, python_reference_us())
    result["python_ref_us"] = round(ref, 2)
    result["tick_40j_90ch_per_ref"] = round(p50 / ref, 3)
    result["tick_demo_per_ref"] = round(result["tick_us_p50_demo"] / ref, 3)

    idx = np.arange(90)
    f = OneEuro(idx, np.full(90, 1.0), np.full(90, 0.1), np.full(90, 1.0))
    x = np.random.default_rng(0).normal(size=90)
    f.apply(x.copy(), 0.001)
    reps = 2000 if quick else 20000
    result["filter_us_per_frame_90ch"] = round(
        min(timeit.repeat(lambda: f.apply(x.copy(), 0.001), number=reps, repeat=3)) / reps * 1e6, 2
    )

    loop = FixedRateLoop(lambda now: None, 1000.0, spin_s=0.0002)
    loop.start()
    time.sleep(2.0 if quick else 10.0)
    loop.stop()
    lat = loop.stats.lateness.values() * 1e6
    result["loop_lateness_us_p50_1khz"] = round(float(np.percentile(lat, 50)), 1)
    result["loop_lateness_us_p99_1khz"] = round(float(np.percentile(lat, 99)), 1)
    result["loop_overruns_1khz"] = loop.stats.overruns
    lateness = demo_loop_lateness_us_p99(1.0, 1) if quick else demo_loop_lateness_us_p99(3.0)
    result["demo_loop_lateness_us_p99"] = round(lateness, 1)
    return result


def _thread_cpu_s() -> dict[str, float]:
    """CPU seconds per live thread of this process, by thread name (Linux /proc)."""
    import os
    import threading

    out = {}
    tick = os.sysconf("SC_CLK_TCK")
    for t in threading.enumerate():
        try:
            with open(f"/proc/self/task/{t.native_id}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except (FileNotFoundError, TypeError):
            continue
        out[t.name] = (int(fields[11]) + int(fields[12])) / tick
    return out


def demo_before_after(seconds: float = 3.0, pairs: int = 3) -> dict[str, float]:
    """The demo as it is against the demo with the contention fixes undone
    (every HID value of every report, a Notifier per CAN bus, the IMU's rate
    frames on the bus), alternated on this machine: lateness p99 and the CPU
    the threads beside the loop take, medians over ``pairs`` runs each."""
    from puppet.daemon import Daemon

    def undo(cfg: Any) -> Any:
        import dataclasses

        devices = []
        for d in cfg.devices:
            if d.driver == "hid":
                d = dataclasses.replace(
                    d, options=dataclasses.replace(d.options, changes_only=False)
                )
            if d.driver == "can":
                d = dataclasses.replace(
                    d, options=dataclasses.replace(d.options, reader="notifier")
                )
            devices.append(d)
        mocks = [
            dataclasses.replace(m, options=dataclasses.replace(m.options, imu_rates=True))
            if m.kind == "can"
            else m
            for m in cfg.mocks
        ]
        return dataclasses.replace(cfg, devices=tuple(devices), mocks=tuple(mocks))

    got: dict[str, list[tuple[float, float]]] = {"before": [], "after": []}
    for _ in range(pairs):
        for label in ("before", "after"):
            cfg = load() if label == "after" else undo(load())
            d = Daemon(cfg)
            d.start()
            try:
                time.sleep(0.5)  # past the start-up
                c0, t0 = _thread_cpu_s(), time.monotonic()
                time.sleep(seconds)
                c1, el = _thread_cpu_s(), time.monotonic() - t0
            finally:
                d.stop()
            beside = sum(c1[n] - c0.get(n, 0.0) for n in c1 if n not in ("loop", "MainThread"))
            p99 = float(d.summary()["loop"]["lateness_us_p99"])
            got[label].append((p99, 100 * beside / el))
    out: dict[str, float] = {}
    for label, rows in got.items():
        out[f"{label}_lateness_us_p99"] = round(float(np.median([r[0] for r in rows])), 1)
        out[f"{label}_cpu_pct_beside_loop"] = round(float(np.median([r[1] for r in rows])), 1)
    out["python_ref_us"] = round(python_reference_us(), 2)
    return out


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(demo_before_after() if "--demo-before-after" in sys.argv else run()))

"""The network benchmark's parts run and report the keys its targets name (no timing asserted)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from puppet.benchmarks import network

pytestmark = pytest.mark.slow
TARGETS = Path(network.__file__).with_name("network_targets.json")


def test_bench_parts_report_every_targeted_key(tmp_path: Path) -> None:
    out = {**network.bench_latency(tmp_path, 1.0), **network.bench_throughput(tmp_path, 1.0)}
    out["net_stage_lateness_ratio"] = 1.0  # run() divides the two lateness runs
    out.update(network.bench_clock(tmp_path, 1.0))
    targets = json.loads(TARGETS.read_text())
    assert set(targets["targets"]) <= set(out), set(targets["targets"]) - set(out)
    assert out["net_samples_per_s"] > 0 and out["net_sample_latency_us_p50"] > 0
    # the clock run knows the true offset: the estimate is in its neighbourhood at least
    assert out["net_clock_offset_error_us"] < 20_000

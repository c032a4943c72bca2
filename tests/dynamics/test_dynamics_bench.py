"""The dynamics benchmark runs and reports the keys its targets name (no timing asserted)."""

from __future__ import annotations

import json
from pathlib import Path

from puppet import compiled
from puppet.benchmarks import dynamics
from puppet.dynamics import kernel

TARGETS = Path(dynamics.__file__).with_name("dynamics_targets.json")


def test_bench_reports_every_targeted_key_and_names_its_build() -> None:
    out = dynamics.run(quick=True)
    spec = json.loads(TARGETS.read_text())
    assert set(spec["targets"]) | set(spec["reported"]) - {
        "dynamics_us_per_tick_pure", "dynamics_compiled_speedup"  # compiled build only
    } <= set(out)  # fmt: skip
    assert out["dynamics_compiled"] == int(compiled.is_compiled(kernel))
    assert ("dynamics_us_per_tick_pure" in out) == compiled.is_compiled(kernel)
    assert out["dynamics_us_per_tick"] > 0 and out["dynamics_spring_joints"] == 40

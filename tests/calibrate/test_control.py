"""The mocks' control file: what a scripted hand writes, the mock reads."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from puppet.mocks.control import ControlFile


def _write(path: Path, data: object) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)
    time.sleep(0.02)  # past the poll interval


def test_held_values_waves_and_the_plug(tmp_path: Path) -> None:
    path = tmp_path / "hand.json"
    _write(path, {"x": 0.25})
    c = ControlFile(path, poll_s=0.0)
    assert c.value("x", 9.0) == 0.25
    assert c.value("unnamed", 9.0) == 9.0
    assert not c.unplugged
    _write(path, {"x": {"shape": "triangle", "period_s": 1.0, "amplitude": 0.5, "offset": 0.1}})
    seen = [c.value("x", 9.0) for _ in range(5) if time.sleep(0.05) is None]
    assert all(-0.4 - 1e-9 <= v <= 0.6 + 1e-9 for v in seen) and len(set(seen)) > 1
    _write(path, {"unplugged": True})
    assert c.unplugged


def test_noise_has_the_asked_spread(tmp_path: Path) -> None:
    path = tmp_path / "hand.json"
    _write(path, {"x": {"shape": "constant", "offset": 1.0, "noise": 0.1}})
    c = ControlFile(path, poll_s=0.0)
    values = [c.value("x", 0.0) for _ in range(2000)]
    mean = sum(values) / len(values)
    std = (sum((v - mean) ** 2 for v in values) / len(values)) ** 0.5
    assert mean == pytest.approx(1.0, abs=0.02) and std == pytest.approx(0.1, rel=0.15)


def test_a_half_written_file_keeps_the_last_good_state(tmp_path: Path) -> None:
    path = tmp_path / "hand.json"
    _write(path, {"x": 0.5})
    c = ControlFile(path, poll_s=0.0)
    assert c.value("x", 0.0) == 0.5
    path.write_text('{"x": 0.')
    time.sleep(0.02)
    assert c.value("x", 0.0) == 0.5
    path.unlink()
    assert c.value("x", 0.0) == 0.5

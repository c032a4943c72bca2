"""End to end: the daemon runs the demo on mock devices and the puppet moves."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from puppet.config import load
from puppet.daemon import Daemon
from puppet.sink import Tick


class Collect:
    name = "collect"

    def __init__(self) -> None:
        self.ticks: list[Tick] = []

    def start(self, ctx) -> None:  # type: ignore[no-untyped-def]
        self.ctx = ctx

    def consume(self, tick: Tick) -> None:
        if tick.index % 10 == 0:
            self.ticks.append(tick.snapshot())

    def close(self) -> None:
        self.closed = True


class Broken(Collect):
    name = "broken"

    def consume(self, tick: Tick) -> None:
        raise OSError(28, "No space left on device")


@pytest.mark.slow
def test_demo_runs_and_joints_move() -> None:
    cfg = load()
    daemon = Daemon(cfg)
    sink, broken = Collect(), Broken()
    daemon.add_sink(sink)
    daemon.add_sink(broken)
    summary = daemon.run(3.0)
    loop = summary["loop"]
    # Sane, not fast: timing targets live in benchmarks/, and a shared 2-core CI box
    # running four in-process device emulators can starve the loop thread.
    assert loop["ticks"] > 0.2 * 3.0 * cfg.daemon.rate_hz, loop
    assert 0.2 * cfg.daemon.rate_hz < loop["achieved_hz"] <= 1.05 * cfg.daemon.rate_hz, loop
    assert 0 <= loop["lateness_us_p50"] <= loop["lateness_us_p99"] <= loop["lateness_us_max"], loop
    assert summary["sink_errors"]["broken"] == loop["ticks"]  # failing sink never stopped the loop
    assert sink.closed
    qs = np.array([t.q for t in sink.ticks])
    sk = daemon.pipeline.skeleton
    moved = {sk.dof_names[i] for i in np.flatnonzero(qs.max(0) - qs.min(0) > 0.05)}
    assert {"head.y", "shoulder_r.z", "elbow_r", "jaw", "elbow_l", "chest.x", "head.z"} <= moved, (
        moved,
        summary,
    )  # driven by the signal mock, the waldo, the CAN IMU and the gamepad
    assert np.all(qs >= sk.lower - 1e-12) and np.all(qs <= sk.upper + 1e-12)
    assert all(d["samples"] > 100 for d in summary["devices"]), summary["devices"]


@pytest.mark.slow
def test_failing_device_goes_offline_and_the_rest_keep_running(tmp_path: Path) -> None:
    text = textwrap.dedent("""
        [[rig.joints]]
        name = "root"
        kind = "ball"
        [[devices]]
        name = "good"
        driver = "signal"
        [devices.options]
        rate_hz = 200
        channels = [{ name = "a", kind = "sine", frequency = 2.0 }]
        [[devices]]
        name = "flaky"
        driver = "signal"
        backoff_max_s = 0.1
        [devices.options]
        rate_hz = 200
        channels = [{ name = "b", kind = "constant", offset = 20.0 }]
        faults = { disconnect_every_s = 0.3 }
        [[devices]]
        name = "absent"
        driver = "signal"
        [devices.options]
        channels = [{ name = "c" }]
        faults = { fail_open = true }
        [[bindings]]
        target = "root.x"
        channel = "good/a"
        calibrate = { out_min = -45.0, out_max = 45.0 }
        [[bindings]]
        target = "root.y"
        channel = "flaky/b"
        calibrate = { in_min = -90.0, in_max = 90.0, out_min = -90.0, out_max = 90.0 }
        stale = { hold_s = 5.0 }
        [[bindings]]
        target = "root.z"
        channel = "absent/c"
    """)
    path = tmp_path / "flaky.toml"
    path.write_text(text)
    daemon = Daemon(load(path))
    sink = Collect()
    daemon.add_sink(sink)
    summary = daemon.run(1.5)
    devs = {d["name"]: d for d in summary["devices"]}
    assert devs["flaky"]["reconnects"] >= 2
    assert devs["absent"]["health"] == "offline" and devs["absent"]["samples"] == 0
    assert devs["good"]["health"] == "ok"
    qs = np.array([t.q for t in sink.ticks])
    dof = daemon.pipeline.skeleton.dof_index
    assert np.ptp(qs[:, dof["root.x"]]) > 1.0  # the good device keeps driving its joint
    # the flaky one holds its value through reconnects (hold_s 5 s > outage)
    assert np.allclose(qs[len(qs) // 2 :, dof["root.y"]], np.radians(20.0), atol=1e-6)
    assert np.all(qs[:, dof["root.z"]] == 0.0)  # the absent device's target stays at rest
    assert summary["loop"]["achieved_hz"] > 100


@pytest.mark.slow
def test_cli_run_prints_json_stats() -> None:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "puppet.cli",
            "run",
            "--duration",
            "1.5",
            "--status",
            "log",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["loop"]["ticks"] > 100
    assert "loop" in out.stdout  # a periodic plain status line when stdout is not a tty


def test_cli_check_exit_codes(tmp_path: Path) -> None:
    ok = subprocess.run(
        [sys.executable, "-m", "puppet.cli", "check"], capture_output=True, text=True
    )
    assert ok.returncode == 0 and "ok" in ok.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text("[daemon]\nrate = 5\n[[rig.joints]]\nname = 'r'\n")
    res = subprocess.run(
        [sys.executable, "-m", "puppet.cli", "check", str(bad)], capture_output=True, text=True
    )
    assert res.returncode == 2
    assert "bad.toml: daemon.rate" in res.stderr and "did you mean 'rate_hz'" in res.stderr


def test_cli_version_and_help() -> None:
    res = subprocess.run(
        [sys.executable, "-m", "puppet.cli", "--version"], capture_output=True, text=True
    )
    assert res.returncode == 0 and res.stdout.startswith("puppet ")
    res = subprocess.run(
        [sys.executable, "-m", "puppet.cli", "--help"], capture_output=True, text=True
    )
    assert res.returncode == 0
    for cmd in ("run", "check", "devices", "bench"):
        assert cmd in res.stdout


def test_import_puppet_never_imports_drivers_or_mocks() -> None:
    code = (
        "import sys, puppet, puppet.cli, puppet.daemon, puppet.config;"
        "bad=[m for m in sys.modules if m.split('.')[0] in ('drivers','mocks')];"
        "print(bad); sys.exit(1 if bad else 0)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert res.returncode == 0, res.stdout


def test_raw_seq_orders_samples_against_ticks() -> None:
    """Replaying the first ``tick.raw_seq`` raw samples rebuilds exactly that tick's frame."""
    from puppet.channels import ChannelTable

    daemon = Daemon(load())
    raw: list = []
    daemon.add_raw_tap(lambda device, samples: raw.extend(samples))
    sink = Collect()
    daemon.add_sink(sink)
    daemon.run(1.0)
    seqs = [t.raw_seq for t in sink.ticks]
    assert seqs == sorted(seqs) and 0 < seqs[-1] <= len(raw)
    for tick in sink.ticks[5::20]:
        table = ChannelTable()
        for name in daemon.channels.names():
            table.index(name)
        table.update_many(raw[: tick.raw_seq])
        n = len(tick.channels)
        assert np.array_equal(table.values[:n], tick.channels)

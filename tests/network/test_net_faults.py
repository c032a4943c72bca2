"""Faults: a router restarted under client sessions; a network partition healed (namespaces).

Either way the stage keeps ticking at its rate and the station's channels go
stale (offline when it lasts), then recover by themselves.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from puppet.config import load
from puppet.daemon import Daemon
from puppet.types import Health
from tests.network.net_helpers import (
    free_port,
    stage_config,
    start_station,
    station_config,
    stop,
    until,
)

pytestmark = pytest.mark.slow


def _router(port: int) -> Any:
    """A Zenoh router, as ``zenohd`` would run one, in this process."""
    import zenoh

    config = zenoh.Config()
    config.insert_json5("mode", '"router"')
    config.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def _health(stage: Daemon) -> Health:
    return stage.pumps[0].status().health


def test_client_sessions_come_back_after_the_router_restarts(tmp_path: Path) -> None:
    port = free_port()
    client = f'mode = "client"\nconnect = ["tcp/127.0.0.1:{port}"]'
    router = _router(port)
    stage = Daemon(load(stage_config(tmp_path, client, {"arms": "offline_after_s = 1.0"})))
    stage.start()
    proc = start_station(station_config(tmp_path, "arms", client))
    try:
        until(lambda: _health(stage) is Health.OK, 20, "the station through the router")
        router.close()
        until(lambda: _health(stage) is Health.STALE, 3, "stale with the router gone")
        until(lambda: _health(stage) is Health.OFFLINE, 4, "offline with the router gone")
        ticks = stage.loop.stats.summary()["ticks"]
        time.sleep(0.5)
        assert stage.loop.stats.summary()["ticks"] - ticks >= 100  # 250 Hz, still ticking
        router = _router(port)
        until(lambda: _health(stage) is Health.OK, 20, "ok again with the router back")
    finally:
        stop(proc)
        stage.stop()
        router.close()


SCENARIO = Path(__file__).with_name("partition_scenario.py")


def _namespaces_work() -> bool:
    if not (shutil.which("unshare") and shutil.which("ip") and shutil.which("nsenter")):
        return False
    probe = subprocess.run(
        ["unshare", "-n", "sh", "-c", "ip link add va type veth peer name vb && ip link del va"],
        capture_output=True, timeout=10,
    )  # fmt: skip
    return probe.returncode == 0


@pytest.mark.skipif(sys.platform != "linux", reason="network namespaces are Linux")
def test_a_partition_and_heal_between_namespaces(tmp_path: Path) -> None:
    if not _namespaces_work():
        pytest.skip("unshare -n with a veth pair is not permitted here")
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]), PUPPET_PURE="1")
    run = subprocess.run(
        ["unshare", "-n", sys.executable, str(SCENARIO), str(tmp_path)],
        capture_output=True, text=True, timeout=90, env=env,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-3000:]
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["stale_during_partition"] and report["ok_after_heal"]
    assert report["ticks_during_partition"] >= 0.8 * 250 * report["partition_s"]

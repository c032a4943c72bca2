"""Run inside ``unshare -n``: a stage here, a station in a second namespace over a veth pair.

Partitions the link (the stage's end down), heals it, and prints one JSON line:
whether the station's channels went stale and came back, and how the loop ticked.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from puppet.config import load
from puppet.daemon import Daemon
from puppet.types import Health
from tests.network.net_helpers import stage_config, start_station, station_config, stop, until

STAGE_IP, STATION_IP, PORT = "10.77.0.1", "10.77.0.2", 7447


def sh(*args: str) -> None:
    subprocess.run(args, check=True, capture_output=True, timeout=10)


def main(tmp: Path) -> int:
    other = subprocess.Popen(["unshare", "-n", "sleep", "120"])  # the station's namespace
    try:
        time.sleep(0.2)
        into = ("nsenter", "-t", str(other.pid), "-n")
        sh("ip", "link", "set", "lo", "up")
        sh("ip", "link", "add", "va", "type", "veth", "peer", "name", "vb")
        sh("ip", "link", "set", "vb", "netns", str(other.pid))
        sh("ip", "addr", "add", f"{STAGE_IP}/24", "dev", "va")
        sh("ip", "link", "set", "va", "up")
        sh(*into, "ip", "link", "set", "lo", "up")
        sh(*into, "ip", "addr", "add", f"{STATION_IP}/24", "dev", "vb")
        sh(*into, "ip", "link", "set", "vb", "up")
        stage = Daemon(load(stage_config(
            tmp, f'listen = ["tcp/{STAGE_IP}:{PORT}"]', {"arms": "offline_after_s = 1.5"}
        )))  # fmt: skip
        stage.start()
        station = station_config(tmp, "arms", f'connect = ["tcp/{STAGE_IP}:{PORT}"]')
        proc = start_station(station, prefix=into)
        try:

            def health() -> Health:
                return stage.pumps[0].status().health

            until(lambda: health() is Health.OK, 30, "the station across the veth pair")
            partition_s = 3.0
            ticks = stage.loop.stats.summary()["ticks"]
            sh("ip", "link", "set", "va", "down")
            stale = bool(until(lambda: health() in (Health.STALE, Health.OFFLINE), 3, "stale"))
            time.sleep(max(0.0, partition_s - 1.0))
            ticked = stage.loop.stats.summary()["ticks"] - ticks
            sh("ip", "link", "set", "va", "up")
            ok = bool(until(lambda: health() is Health.OK, 30, "ok after the heal"))
        finally:
            stop(proc)
            stage.stop()
        print(json.dumps({
            "stale_during_partition": stale, "ok_after_heal": ok,
            "ticks_during_partition": ticked, "partition_s": partition_s - 1.0,
        }))  # fmt: skip
        return 0
    finally:
        other.kill()
        other.wait()


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))

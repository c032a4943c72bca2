"""Take control and poses over a real Zenoh link between two daemons (separate processes).

Needs no station wire: the stage leads its takes and publishes poses, the
station follows; a remote viewer reads the poses. Each process binds only
127.0.0.1 on a free port.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from puppet.take.reader import read_take

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]

RIG = """
[daemon]
rate_hz = 100
[rig]
name = "r"
[[rig.joints]]
name = "root"
kind = "ball"
[[rig.joints]]
name = "arm"
parent = "root"
kind = "hinge"
axis = [0, 0, 1]
offset = [0, 1, 0]
[[devices]]
name = "sig"
driver = "signal"
[devices.options]
rate_hz = 100
channels = [{ name = "a", kind = "sine", frequency = 1.0 }]
[[bindings]]
target = "arm"
channel = "sig/a"
calibrate = { in_min = -1, in_max = 1, out_min = -45, out_max = 45 }
[[outputs]]
name = "take"
kind = "take-control"
"""


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _run(*args: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(REPO), "PUPPET_PURE": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "puppet", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def test_the_station_records_the_stage_take_and_a_viewer_sees_poses(tmp_path: Path) -> None:
    port = _port()
    stage = tmp_path / "stage.toml"
    lead_rig = RIG.replace(
        'kind = "take-control"', 'kind = "take-control"\noptions = { lead = true }'
    )
    stage.write_text(
        textwrap.dedent(lead_rig)
        + f'[network]\nstage = "live"\nport = {port}\n[record]\ndir = "takes/stage"\n'
        + '[[outputs]]\nname = "pose"\nkind = "pose"\n'
    )
    station = tmp_path / "station.toml"
    station.write_text(
        textwrap.dedent(RIG)
        + f'[network]\nstage = "live"\nstation = "face"\nconnect = ["tcp/127.0.0.1:{port}"]\n'
        + '[record]\ndir = "takes/face"\n'
    )
    lead = _run("run", str(stage), "--headless", "--status", "off", "--duration", "10",
                "--record", str(tmp_path / "takes" / "stage"), "--json")  # fmt: skip
    time.sleep(1.5)  # the station joins the running take (the lead repeats its start)
    face = _run("run", str(station), "--headless", "--status", "off", "--duration", "16")
    view = _run("view", "--stage", "live", "--connect", f"tcp/127.0.0.1:{port}",
                "--duration", "2.5", "--headless", "--json", "--wait", "20")  # fmt: skip
    _, err = lead.communicate(timeout=90)
    v_out, v_err = view.communicate(timeout=60)
    face.communicate(timeout=90)
    assert lead.returncode == 0, err[-2000:]
    (stage_take,) = (tmp_path / "takes" / "stage").glob("*.mcap")
    face_takes = list((tmp_path / "takes" / "face").glob("*.mcap"))
    assert [p.name for p in face_takes] == [stage_take.name]  # same take, same name
    take = read_take(face_takes[0])
    kinds = [e["kind"] for e in take.events]
    assert "take.sync" in kinds and kinds.count("record.start") == 1
    # the stage's stop ended the station's take, long before the station's own end
    stage_end = read_take(stage_take).events[-1]
    assert stage_end["kind"] == "record.stop"
    assert take.duration > 1.0 and take.times[-1] < stage_end["t"] + 0.5, (
        take.times[-1],
        stage_end,
    )
    sync = next(e for e in take.events if e["kind"] == "take.sync")["data"]
    assert sync["late"] is True  # it joined a take already running
    # one machine, one clock: the offset is the link's latency plus the repeat's age
    assert abs(sync["offset_s"]) < 0.2, sync
    assert view.returncode == 0, v_err
    seen = json.loads(v_out.strip().splitlines()[-1])
    assert seen["poses"] > 50 and seen["bad"] == 0

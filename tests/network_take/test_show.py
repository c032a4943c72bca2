"""The three-station show on loopback, as separate processes (``puppet show``).

Runs configs/stations/ on a free port for a few seconds with recording on,
with a remote viewer and a remote recorder beside it, and checks what the
stage received, that every station recorded the stage's take, and that the
takes merge and re-solve.
"""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from puppet import registry
from puppet.take.merge import merge_and_resolve
from puppet.take.reader import read_take
from puppet.take.resolve import resolve_take

pytestmark = pytest.mark.slow
REPO = Path(__file__).resolve().parents[2]
SHOW_S = 14.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(REPO), "PUPPET_PURE": "1"}


def _puppet(*args: str, **kwargs: Any) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "puppet", *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env(), **kwargs,
    )  # fmt: skip


@pytest.fixture(scope="module")
def show(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    for kind in ("driver", "output"):
        if not registry.available(kind, "station"):
            pytest.skip(f"this tree has no station {kind} (net-core's branch brings it)")
    root = tmp_path_factory.mktemp("show")
    (root / "characters").symlink_to(REPO / "configs" / "characters")
    stations = root / "stations"
    stations.mkdir()
    port = _free_port()
    for src in (REPO / "configs" / "stations").glob("*.toml"):
        (stations / src.name).write_text(src.read_text().replace("7447", str(port)))
    endpoint = f"tcp/127.0.0.1:{port}"
    run = _puppet(
        "show", str(stations / "show.toml"), "--duration", str(SHOW_S), "--record",
        "--headless", "--status", "off", "--json",
    )  # fmt: skip
    # the viewer and the recorder start once the stage records (a loaded machine is slow)
    deadline = time.monotonic() + 60
    while not list((stations / "takes" / "stage").glob("*.partial")):
        assert run.poll() is None and time.monotonic() < deadline, "the stage never recorded"
        time.sleep(0.2)
    common = ("--stage", "show1", "--connect", endpoint, "--wait", "20")
    view = _puppet("view", *common, "--duration", "3", "--headless", "--json")
    record = _puppet("record", *common, "--out", str(root / "remote"), "--duration", "4", "--json")
    out, err = run.communicate(timeout=120)
    v_out, v_err = view.communicate(timeout=60)
    r_out, r_err = record.communicate(timeout=60)
    assert run.returncode == 0, err[-3000:]
    return {
        "root": root,
        "stations": stations,
        "summary": json.loads(out.strip().splitlines()[-1]),
        "log": err,
        "view": (view.returncode, v_out, v_err),
        "record": (record.returncode, r_out, r_err),
    }


def test_the_stage_received_every_station(show: dict[str, Any]) -> None:
    stage = show["summary"]["stage"]
    devices = {d["name"]: d for d in stage["devices"]}
    for name in ("body", "face", "arms"):
        assert devices[name]["samples"] > 100, (name, devices[name], show["log"][-2000:])
    assert stage["loop"]["ticks"] > 200
    assert all(not s["gave_up"] and s["restarts"] == 0 for s in show["summary"]["stations"])
    assert "[face] started" in show["log"] and "[arms] stopped:" in show["log"]


def test_every_station_recorded_the_stage_take_and_they_merge(show: dict[str, Any]) -> None:
    takes = show["stations"] / "takes"
    names = {
        d: sorted(p.name for p in (takes / d).glob("*.mcap")) for d in ("stage", "face", "arms")
    }
    assert len(names["stage"]) == 1, names
    (name,) = names["stage"]
    assert names["face"] == [name] and names["arms"] == [name]  # one take, one name
    stage_take = read_take(takes / "stage" / name)
    for channel in ("face/pad/r2", "arms/waldo/1/position", "body/right_x", "arms/clock/offset_us"):
        assert channel in stage_take.raw.names, stage_take.raw.names
    out = show["root"] / "merged.mcap"
    report = merge_and_resolve(
        [str(takes / d / name) for d in ("stage", "face", "arms")], out, resolve=True
    )
    assert "face (" in report and "arms (" in report and "re-solved" in report
    merged = read_take(out)
    assert len(merged.times) > 100
    for channel in ("face/pad/cross", "arms/waldo/4/position", "body/left_x"):
        assert channel in merged.raw.names
    # one machine, one clock: the estimates are near zero (ms off on a loaded machine)
    for station in report.split("stations: ")[1].split("; stage")[0].split("), "):
        assert "ms" in station
    offsets = merged.header["extra"]["merged"]["stations"]
    assert all(abs(s["offset_s"]) < 0.05 for s in offsets.values()), offsets
    jaw = merged.targets[:, merged.target_names.index("expr.aa")]
    assert np.ptp(jaw) > 0.2  # the face station's trigger moved the mouth


def test_a_remote_viewer_saw_the_poses(show: dict[str, Any]) -> None:
    code, out, err = show["view"]
    assert code == 0, (out, err)
    seen = json.loads(out.strip().splitlines()[-1])
    assert seen["stage"] == "show1" and seen["poses"] > 20 and seen["bad"] == 0


def test_a_remote_recorder_followed_the_take(show: dict[str, Any]) -> None:
    code, out, err = show["record"]
    assert code == 0, err
    (path,) = json.loads(out.strip().splitlines()[-1])["takes"]
    take = read_take(path)
    assert len(take.times) > 20 and "face/pad/r2" in take.raw.names
    assert "arms/waldo/2/position" in take.raw.names and "body/right_x" in take.raw.names
    again = show["root"] / "remote-resolved.mcap"
    resolve_take(Path(path), again)
    assert len(read_take(again).times) == len(take.times)


@pytest.mark.gl
def test_render_works_on_the_merged_take(show: dict[str, Any], tmp_path: Path) -> None:
    merged = show["root"] / "merged.mcap"
    if not merged.exists():
        pytest.skip("the merge test did not run")
    png = tmp_path / "frame.png"
    run = subprocess.run(
        [sys.executable, "-m", "puppet", "render", str(merged), "--out", str(png), "--time", "2",
         "--size", "320x240"],
        capture_output=True, text=True, env=_env(), timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    from PIL import Image

    pixels = np.asarray(Image.open(png))
    assert pixels.shape == (240, 320, 3) and pixels.std() > 5


def test_a_killed_station_is_restarted_and_its_take_parts_merge(tmp_path: Path) -> None:
    import re
    import signal
    import threading

    for kind in ("driver", "output"):
        if not registry.available(kind, "station"):
            pytest.skip(f"this tree has no station {kind} (net-core's branch brings it)")
    (tmp_path / "characters").symlink_to(REPO / "configs" / "characters")
    stations = tmp_path / "stations"
    stations.mkdir()
    port = _free_port()
    for src in (REPO / "configs" / "stations").glob("*.toml"):
        (stations / src.name).write_text(src.read_text().replace("7447", str(port)))
    run = _puppet("show", str(stations / "show.toml"), "--duration", "16", "--record",
                  "--headless", "--status", "off")  # fmt: skip
    lines: list[str] = []
    assert run.stderr is not None
    reader = threading.Thread(target=lambda: lines.extend(run.stderr or []), daemon=True)
    reader.start()
    arms = stations / "takes" / "arms"
    deadline = time.monotonic() + 60
    while not list(arms.glob("*.partial")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(1.5)
    pid = next(
        int(m.group(1))
        for line in list(lines)
        if (m := re.search(r"\[arms\] started \(pid (\d+)\)", line))
    )
    os.kill(pid, signal.SIGKILL)  # mid-take: its take is left as a .partial
    run.wait(timeout=120)  # (not communicate: the reader thread owns stderr)
    reader.join(timeout=5)
    log = "".join(lines)
    assert "[arms] exited with code -9" in log and "restarting" in log, log[-3000:]
    (stage_take,) = (stations / "takes" / "stage").glob("*.mcap")
    parts = sorted(arms.glob("*.mcap"), key=lambda p: len(p.name))  # recovered first, the rest
    assert [p.name for p in parts] == [stage_take.name, f"{stage_take.stem}-r2.mcap"], parts
    face = stations / "takes" / "face" / stage_take.name
    out = tmp_path / "merged.mcap"
    specs = [str(stage_take), str(face)] + [f"arms={p}" for p in parts]
    report = merge_and_resolve(specs, out, resolve=True)
    assert "arms (" in report
    merged = read_take(out)
    t, _ = merged.raw.series("arms/waldo/1/position")
    assert len(t) > 100 and merged.header["extra"]["merged"]["stations"]["arms"]["takes"]

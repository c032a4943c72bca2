"""``puppet take merge``: station takes merged re-solve like one take recorded locally."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from takes import ARMS, FACE, LOCAL, STAGE, ensure_station_driver, record, streams

from puppet.errors import TakeError
from puppet.sink import Event
from puppet.take.merge import merge_and_resolve, merge_takes
from puppet.take.reader import read_take
from puppet.take.resolve import resolve_take
from puppet.types import Sample

TICKS = [k / 100 for k in range(150)]
ARMS_OFFSET = 7.25  # the arms machine's clock runs 7.25 s ahead of the stage's


@pytest.fixture(autouse=True)
def _station_driver() -> None:
    ensure_station_driver()


def _show(tmp_path: Path, *, sync: bool = True, clock: bool = False) -> dict[str, Path]:
    """A local take, the stage's (lossy live copies) and the two stations' own takes.

    ``sync``: the arms take has the take control's ``take.sync`` event;
    ``clock``: the stage recorded the station driver's ``arms/clock/offset_us``.
    """
    feeds = streams()
    local, local_q = record(LOCAL, tmp_path, "local", feeds, ticks=TICKS)
    stage_feeds = dict(feeds)
    if clock:  # stage − station, µs, a few pings a second
        stage_feeds["clock"] = [
            Sample("arms/clock/offset_us", -ARMS_OFFSET * 1e6, None, 0.25 * k + 0.011)
            for k in range(6)
        ]
    stage, _ = record(
        STAGE, tmp_path, "stage", stage_feeds, ticks=TICKS,
        rename={"pad": "face/pad", "waldo": "arms/waldo"}, keep=0.7,
    )  # fmt: skip
    face, _ = record(
        FACE, tmp_path, "face", {"pad": feeds["pad"]}, ticks=[t + 0.004 for t in TICKS]
    )
    sync_event = Event("take.sync", 0.05 + ARMS_OFFSET, {"offset_s": ARMS_OFFSET, "rtt_s": 3e-4})
    arms, _ = record(
        ARMS, tmp_path, "arms", {"waldo": feeds["waldo"]}, ticks=[t + 0.002 for t in TICKS],
        offset=ARMS_OFFSET, events=[sync_event] if sync else [],
    )  # fmt: skip
    np.save(tmp_path / "local_q.npy", local_q)
    return {"local": local, "stage": stage, "face": face, "arms": arms}


def test_merged_stations_resolve_like_the_local_take(tmp_path: Path) -> None:
    takes = _show(tmp_path)
    local_q = np.load(tmp_path / "local_q.npy")
    merged = tmp_path / "merged.mcap"
    report = merge_takes([str(takes["stage"]), str(takes["face"]), str(takes["arms"])], merged)
    assert report.stations["arms"]["offset_s"] == pytest.approx(ARMS_OFFSET)
    assert report.stations["face"]["prefix"] == "face" and report.dropped_live > 0
    take = read_take(merged)
    assert not take.exact_replay  # merged order is by time
    for name in ("face/pad/jaw", "face/pad/blink", "arms/waldo/1/position"):
        assert name in take.raw.names
    assert np.all(np.diff(take.raw.receive_time) >= -1e-3)  # batches in receive-time order
    # the stage's own (lossy) poses are kept for render; re-solving gives the local show
    assert len(take.times) == len(TICKS)
    out = tmp_path / "resolved.mcap"
    resolve_take(merged, out)
    resolved = read_take(out)
    local = read_take(takes["local"])
    assert np.allclose(local.q, local_q)
    assert resolved.q.shape == local_q.shape
    np.testing.assert_allclose(resolved.q, local_q, atol=1e-9)
    # and it is not so by accident: the stage's live (lossy) poses differ
    assert not np.allclose(take.q, local_q, atol=1e-6)


def _split(src: Path, at: float, tmp: Path) -> tuple[Path, Path]:
    """A station's take as two parts before/after ``at`` (it restarted there)."""
    from puppet.take import format as fmt
    from puppet.take.reader import iter_messages
    from puppet.take.writer import TakeWriter

    header = read_take(src).header
    parts = (TakeWriter(tmp / "t1.mcap", header), TakeWriter(tmp / "t1-r2.mcap", header))
    for topic, msg in iter_messages(src):
        if topic == fmt.HEADER:
            continue
        t = json.loads(msg.data).get("t", 0.0)
        parts[0 if t < at else 1].copy(topic, msg.log_time, msg.data)
    return parts[0].finish(), parts[1].finish()


def test_a_station_in_two_parts_merges_whole(tmp_path: Path) -> None:
    takes = _show(tmp_path)
    (tmp_path / "parts").mkdir()
    first, second = _split(takes["face"], 0.7, tmp_path / "parts")
    merged = tmp_path / "merged.mcap"
    specs = [str(takes["stage"]), f"face={first}", f"face={second}", str(takes["arms"])]
    report = merge_takes(specs, merged)
    assert len(report.stations["face"]["takes"]) == 2
    out = tmp_path / "resolved.mcap"
    resolve_take(merged, out)
    np.testing.assert_allclose(read_take(out).q, np.load(tmp_path / "local_q.npy"), atol=1e-9)


def test_the_station_drivers_clock_channel_retimes(tmp_path: Path) -> None:
    takes = _show(tmp_path, sync=False, clock=True)
    merged = tmp_path / "merged.mcap"
    report = merge_takes([str(takes["stage"]), str(takes["face"]), str(takes["arms"])], merged)
    assert report.stations["arms"]["offsets"] > 0
    assert report.stations["arms"]["offset_s"] == pytest.approx(ARMS_OFFSET)
    assert "arms/clock/offset_us" in read_take(merged).raw.names  # the stage's record stays
    out = tmp_path / "resolved.mcap"
    resolve_take(merged, out)
    np.testing.assert_allclose(read_take(out).q, np.load(tmp_path / "local_q.npy"), atol=1e-9)


def test_without_offsets_the_arms_times_stay_and_the_pose_differs(tmp_path: Path) -> None:
    takes = _show(tmp_path)
    local_q = np.load(tmp_path / "local_q.npy")
    # The same arms take with its offset event removed: its samples land 7 s late.
    from puppet.take import format as fmt
    from puppet.take.reader import iter_messages
    from puppet.take.writer import TakeWriter

    bare = tmp_path / "arms-bare.mcap"
    writer = TakeWriter(bare, read_take(takes["arms"]).header)
    for topic, msg in iter_messages(takes["arms"]):
        if topic == fmt.HEADER or (topic == fmt.EVENTS and b"take.sync" in msg.data):
            continue
        writer.copy(topic, msg.log_time, msg.data)
    writer.finish()
    merged = tmp_path / "merged.mcap"
    report = merge_takes([str(takes["stage"]), str(takes["face"]), str(bare)], merged)
    assert report.stations["arms"]["offsets"] == 0
    assert "no clock offset" in report.describe()
    out = tmp_path / "resolved.mcap"
    resolve_take(merged, out)
    assert not np.allclose(read_take(out).q, local_q, atol=1e-3)


def test_stations_only_with_the_stage_config_are_resolved(tmp_path: Path) -> None:
    takes = _show(tmp_path)
    config = tmp_path / "stage" / "config.toml"
    out = tmp_path / "only-stations.mcap"
    text = merge_and_resolve([f"face={takes['face']}", str(takes["arms"])], out, config)
    assert "re-solved" in text
    take = read_take(out)
    assert len(take.times) > 100 and "arms/waldo/2/position" in take.raw.names
    assert take.header["extra"]["merged"]["stations"]["arms"]["offset_s"] == ARMS_OFFSET
    arm = take.dof("arm")
    assert np.ptp(arm[20:]) > 0.5  # the arm moved with the waldo


def test_bad_inputs_are_one_line_errors(tmp_path: Path) -> None:
    takes = _show(tmp_path)
    out = tmp_path / "m.mcap"
    with pytest.raises(TakeError, match="no stage take"):
        merge_takes([str(takes["face"])], out)
    with pytest.raises(TakeError, match="more than one stage take"):
        merge_takes([str(takes["stage"]), str(takes["stage"])], out)
    with pytest.raises(TakeError, match="station 'face' twice over the same time"):
        merge_takes([str(takes["stage"]), str(takes["face"]), f"face={takes['face']}"], out)
    with pytest.raises(TakeError, match="not a station device of the stage config"):
        merge_takes([str(takes["stage"]), f"legs={takes['face']}"], out)
    with pytest.raises(TakeError, match="cannot tell which station"):
        merge_takes([str(takes["stage"]), str(takes["local"])], out)
    with pytest.raises(TakeError, match="no such take"):
        merge_takes([str(tmp_path / "nope.mcap")], out)
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


def test_cli_merge_then_info(tmp_path: Path, repo: Path) -> None:
    takes = _show(tmp_path)
    out = tmp_path / "cli.mcap"
    env = {
        "PYTHONPATH": f"{repo}:{Path(__file__).parent}",
        "PUPPET_PURE": "1",
        "PATH": "/usr/bin:/bin",
    }
    # the stage config needs the station driver: the CLI run gets it from this tree
    code = (
        "import sys, takes; takes.ensure_station_driver(); from puppet.cli import main; "
        "sys.exit(main(sys.argv[1:]))"
    )
    run = subprocess.run(
        [sys.executable, "-c", code, "take", "merge", str(takes["stage"]), str(takes["face"]),
         str(takes["arms"]), "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "merged →" in run.stdout and "arms (" in run.stdout
    again = subprocess.run(
        [sys.executable, "-c", code, "take", "merge", str(takes["face"]), "--out", str(out)],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert again.returncode == 1 and again.stderr.count("\n") == 1, again.stderr
    info = subprocess.run(
        [sys.executable, "-c", code, "take", "info", str(out), "--json"],
        capture_output=True, text=True, env=env, timeout=120,
    )  # fmt: skip
    assert json.loads(info.stdout)["complete"] is True


@pytest.mark.gl
def test_render_draws_a_merged_take(tmp_path: Path) -> None:
    from PIL import Image

    from puppet.cli import main

    takes = _show(tmp_path)
    merged = tmp_path / "merged.mcap"
    merge_and_resolve([str(takes["stage"]), str(takes["face"]), str(takes["arms"])], merged)
    png = tmp_path / "frame.png"
    assert main(["render", str(merged), "--out", str(png), "--time", "1", "--size", "160x120"]) == 0
    pixels = np.asarray(Image.open(png))
    assert pixels.shape == (120, 160, 3) and pixels.std() > 3

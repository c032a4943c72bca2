"""Re-solve: the recorded frame (samples by ``raw_seq``, freshness) replays exactly."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

from puppet.channels import ChannelTable
from puppet.clock import ManualClock
from puppet.config import load
from puppet.pipeline import Pipeline
from puppet.sink import SinkContext
from puppet.take import format as fmt
from puppet.take.config import RecordSection
from puppet.take.reader import iter_messages, read_take
from puppet.take.recorder import RecorderSink
from puppet.take.resolve import resolve_take
from puppet.take.writer import TakeWriter
from puppet.types import ChannelSpec, Sample

CONFIG = """
[daemon]
rate_hz = 100

[rig]
name = "leg"

[[rig.joints]]
name = "hip"
kind = "hinge"
axis = [1.0, 0.0, 0.0]
limits = [[-90, 90]]

[[devices]]
name = "d"
driver = "signal"
[devices.options]
channels = [{ name = "x", kind = "sine", frequency = 1.0 }]

[[bindings]]
target = "hip"
channel = "d/x"
calibrate = { in_min = -1.0, in_max = 1.0, out_min = -60.0, out_max = 60.0 }
smoothing = { kind = "one_euro", min_cutoff = 1.0, beta = 0.1 }
stale = { hold_s = 0.02, ease_s = 0.05, rest = 0 }
"""


def _record_live(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """A live run by hand, with the daemon's races made certain.

    Some samples arrive (receive time) before a tick but reach the table just
    after the tick copied its frame; the channel goes stale after 15 ms, which
    only its driver knows (a take's config does not).
    """
    config_path = tmp_path / "leg.toml"
    config_path.write_text(CONFIG)
    cfg = load(config_path)
    table = ChannelTable()
    live = Pipeline(cfg, table)
    table.declare(ChannelSpec("d/x", stale_after_s=0.015))
    taps: list = []
    ctx = SinkContext(
        skeleton=live.skeleton,
        channel_names=table.names,
        target_names=live.mapping.names,
        config=cfg,
        raw_tap=taps.append,
    )
    rec = RecorderSink("rec", RecordSection(dir=tmp_path / "takes"), ManualClock(0.0))
    rec.start(ctx)
    rec.record("live")

    def feed(samples: Sequence[Sample]) -> None:
        with table.lock:  # as the daemon does: apply and tap under the table lock
            table.update_many(samples)
            for tap in taps:
                tap("d", samples)

    rng = np.random.default_rng(7)
    q = []
    for k in range(150):
        now = 0.01 * k
        if k % 7 < 5:  # gaps of two ticks: stale live, fresh by the default stale time
            feed([Sample("d/x", float(rng.uniform(-1, 1)), None, now - 0.006)])
        tick = live.step(now)
        if k % 3 == 0:  # received before this tick, applied after its frame
            feed([Sample("d/x", float(rng.uniform(-1, 1)), float(k), now - 0.002)])
        q.append(tick.q.copy())
        rec.consume(tick)
    rec.close()
    assert rec.finished and rec.drops == 0
    return rec.finished[0], np.array(q)


def _as_format_1(src: Path, dst: Path) -> None:
    """The take as the first format wrote it: no sample numbers, no frame info."""
    header = read_take(src).header
    writer = TakeWriter(dst, {**header, "format_version": 1})
    for topic, msg in iter_messages(src):
        if topic == fmt.HEADER:
            continue
        data = json.loads(msg.data)
        for key in ("seq", "raw_seq", "stale", "channels"):
            if topic != fmt.RAW or key != "channels":
                data.pop(key, None)
        writer.copy(topic, msg.log_time, fmt.encode(data))
    writer.finish()


def test_resolve_with_the_same_config_is_exact(tmp_path: Path) -> None:
    take_path, live_q = _record_live(tmp_path)
    take = read_take(take_path)
    assert take.exact_replay and np.array_equal(take.q, live_q)
    assert take.header["format_version"] == fmt.FORMAT_VERSION
    out = tmp_path / "same.mcap"
    assert "exactly" in resolve_take(take_path, out)
    again = read_take(out)
    assert np.array_equal(again.q, live_q)
    assert np.array_equal(again.raw_seq, take.raw_seq) and again.exact_replay
    # The re-solved take keeps the numbering, so it re-solves exactly again.
    resolve_take(out, tmp_path / "twice.mcap")
    assert np.array_equal(read_take(tmp_path / "twice.mcap").q, live_q)


def test_format_1_takes_stay_readable_and_resolve_by_time(tmp_path: Path) -> None:
    take_path, live_q = _record_live(tmp_path)
    old = tmp_path / "old.mcap"
    _as_format_1(take_path, old)
    take = read_take(old)
    assert not take.exact_replay and np.array_equal(take.q, live_q)
    assert np.all(take.raw_seq == -1) and np.all(take.raw.seq == -1)
    out = tmp_path / "old-resolved.mcap"
    assert "recorded tick times" in resolve_take(old, out)
    by_time = read_take(out)
    assert by_time.q.shape == live_q.shape
    # By receive times, the late samples land a tick early: close, but not the take.
    assert not np.array_equal(by_time.q, live_q)
    # The re-solve numbers its samples, and re-solves itself exactly.
    assert by_time.exact_replay
    resolve_take(out, tmp_path / "old-twice.mcap")
    assert np.array_equal(read_take(tmp_path / "old-twice.mcap").q, by_time.q)


@pytest.mark.parametrize("rate", [50.0, 200.0])
def test_resolve_at_a_new_rate_steps_by_time(tmp_path: Path, rate: float) -> None:
    take_path, _ = _record_live(tmp_path)
    out = tmp_path / "rate.mcap"
    assert f"at {rate:.4g} Hz" in resolve_take(take_path, out, rate_hz=rate)
    new = read_take(out)
    assert abs(len(new.times) - rate * 1.49) <= 2
    assert np.all(np.diff(new.raw_seq) >= 0)

"""Recorder: contents, control, names, write errors, crash recovery."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from take_helpers import FakeContext, TickMaker, small_skeleton

from puppet.clock import ManualClock
from puppet.errors import TakeError
from puppet.sink import Event
from puppet.take.config import RecordSection
from puppet.take.reader import read_take
from puppet.take.recorder import RecorderSink
from puppet.take.recovery import recover_dir
from puppet.take.writer import take_path
from puppet.types import Sample

HERE = Path(__file__).resolve().parent


def _sink(tmp_path: Path, **kw: object) -> tuple[RecorderSink, FakeContext, TickMaker, ManualClock]:
    sk = small_skeleton()
    fake = FakeContext(sk, ["pad/x", "pad/button"], ["knee", "pelvis.x"])
    clock = ManualClock(10.0)
    opts = RecordSection(dir=tmp_path, **kw)  # type: ignore[arg-type]
    sink = RecorderSink("rec", opts, clock)
    sink.start(fake.ctx)
    return sink, fake, TickMaker(sk, 2, 2), clock


def test_records_raw_targets_solved_events(tmp_path: Path) -> None:
    sink, fake, maker, clock = _sink(tmp_path)
    sink.record("first")
    for i in range(50):
        t = clock.now()
        fake.raw("pad", [Sample("pad/x", i * 0.1, i * 0.01, t), Sample("pad/button", 0.0, None, t)])
        events = (Event("marker", t, {"label": "here"}),) if i == 20 else ()
        sink.consume(maker.tick(i, t, events))
        clock.advance(0.01)
    sink.close()
    assert sink.finished == [tmp_path / "first.mcap"] and sink.drops == 0
    take = read_take(tmp_path / "first.mcap")
    assert take.header["dofs"] == list(maker.skeleton.dof_names)
    assert take.header["targets"] == ["knee", "pelvis.x"]
    assert take.header["rig"]["joints"][1]["name"] == "knee"
    assert take.q.shape == (50, maker.skeleton.n_dofs) and take.targets.shape == (50, 2)
    assert np.allclose(take.targets[:, 0], np.arange(50))
    t, v = take.raw.series("pad/x")
    assert np.allclose(v, np.arange(50) * 0.1) and np.allclose(t, 10.0 + np.arange(50) * 0.01)
    dt = take.raw.device_time[take.raw.channel == take.raw.names.index("pad/x")]
    assert np.allclose(dt, np.arange(50) * 0.01)
    assert np.all(np.isnan(take.raw.device_time[take.raw.channel == 1]))
    kinds = [e["kind"] for e in take.events]
    assert kinds[0] == "record.start" and "marker" in kinds and kinds[-1] == "record.stop"
    assert not list(tmp_path.glob("*.partial"))


def test_button_toggles_and_marks(tmp_path: Path) -> None:
    sink, _, maker, clock = _sink(tmp_path, toggle="pad/button", mark="pad/x")
    presses = [0, 1, 1, 0, 0, 0, 1, 0]  # press → start, press → stop
    for i, b in enumerate(presses):
        marks = 1.0 if i == 4 else 0.0
        sink.consume(maker.tick(i, clock.now(), channels=[marks, float(b)]))
        clock.advance(0.01)
    sink.close()
    assert len(sink.finished) == 1
    take = read_take(sink.finished[0])
    assert len(take.times) == 5  # ticks 1..5 while recording
    assert any(e["kind"] == "marker" for e in take.events)


def test_events_control_recording(tmp_path: Path) -> None:
    sink, _, maker, clock = _sink(tmp_path)
    sink.consume(maker.tick(0, clock.now(), (Event("record.start", 0.0, {"name": "ev"}),)))
    sink.consume(maker.tick(1, clock.now()))
    sink.consume(maker.tick(2, clock.now(), (Event("record.toggle", 0.0),)))
    sink.close()
    assert sink.finished == [tmp_path / "ev.mcap"]


@pytest.mark.parametrize("bad", ["../escape", "/etc/passwd", "a/b", "..", "", ".hidden", "x" * 200])
def test_take_names_cannot_escape(tmp_path: Path, bad: str) -> None:
    with pytest.raises(TakeError):
        take_path(tmp_path, bad)


def test_write_error_is_reported_and_loop_continues(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    sink, fake, maker, clock = _sink(tmp_path)
    sink.record("full")
    sink.consume(maker.tick(0, clock.now()))
    assert sink.wait_idle()
    from puppet.take import writer as wmod

    def disk_full(self: object, *a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(wmod.TakeWriter, "solved", disk_full)
    for i in range(1, 20):
        sink.consume(maker.tick(i, clock.now()))  # never raises, never blocks
    assert sink.wait_idle()
    assert sink.errors == 1 and not sink.recording
    assert any(e.kind == "record.error" and "space" in e.data["error"] for e in fake.events)
    sink.close()
    monkeypatch.undo()
    # What was synced before the error is recoverable.
    recovered = recover_dir(tmp_path)
    assert recovered and recovered[0].path is not None
    assert len(read_take(recovered[0].path).times) <= 1


def test_recover_at_start_and_prefix(tmp_path: Path) -> None:
    sink, _, maker, clock = _sink(tmp_path)
    sink.record("crash")
    for i in range(30):
        sink.consume(maker.tick(i, clock.now()))
        clock.advance(0.01)
    assert sink.wait_idle()
    time.sleep(0.25)  # past a sync interval: on disk
    partial = tmp_path / "crash.mcap.partial"
    size = partial.stat().st_size
    with open(partial, "r+b") as f:  # tear the tail as a crash would
        f.truncate(size - 7)
    # A fresh recorder recovers leftovers at start.
    sink2, *_ = _sink(tmp_path)
    sink2.close()
    assert [r.path for r in sink2.recovered] == [tmp_path / "crash.mcap"]
    take = read_take(tmp_path / "crash.mcap")
    assert take.header["recovered"] is True
    assert len(take.times) >= 1
    assert np.array_equal(take.targets[:, 0], np.arange(len(take.times)))
    sink.close()


@pytest.mark.slow
def test_kill_minus_nine_keeps_a_synced_prefix(tmp_path: Path) -> None:
    rng = random.Random(7)
    for trial in range(4):
        d = tmp_path / f"t{trial}"
        proc = subprocess.Popen(
            [sys.executable, str(HERE / "record_forever.py"), str(d)],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert proc.stdout is not None
        assert proc.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + rng.uniform(0.15, 0.8)
        synced = -1
        os.set_blocking(proc.stdout.fileno(), False)
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if line.startswith("synced"):
                synced = max(synced, int(line.split()[1]))
            else:
                time.sleep(0.002)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        for line in proc.stdout.read().splitlines():  # printed before the kill landed
            if line.startswith("synced"):
                synced = max(synced, int(line.split()[1]))
        assert synced >= 0, "the recorder never reported a sync"
        recovered = recover_dir(d)
        assert len(recovered) == 1 and recovered[0].path is not None
        take = read_take(recovered[0].path)
        ticks = take.targets[:, 0]
        assert np.array_equal(ticks, np.arange(len(ticks))), "not a contiguous prefix"
        assert len(ticks) - 1 >= synced, f"lost synced ticks: have {len(ticks)}, synced {synced}"
        _raw_t, raw_v = take.raw.series("dev/0")
        assert np.array_equal(raw_v, np.arange(len(raw_v)))


def test_recorder_announces_takes_for_the_hud(tmp_path: Path) -> None:
    """``record.start``/``record.stop`` with ``{"take": name}``; the HUD shows REC from them."""
    from puppet.view.hud import RecordState

    sink, fake, maker, clock = _sink(tmp_path)
    hud = RecordState()
    toggle = (Event("record.toggle", clock.now(), {"name": "first"}),)
    for i, events in enumerate([toggle, (), (), (Event("record.start", 0.0, {"name": "b"}),)]):
        sink.consume(maker.tick(i, clock.now(), events))
        assert sink.wait_idle()
    posted = [(e.kind, e.data.get("take")) for e in fake.events]
    assert posted == [("record.start", "first"), ("record.stop", "first"), ("record.start", "b")]
    hud.feed(fake.events)
    assert hud.recording and hud.take == "b"
    # The announcements come back in the next ticks: they are news, not commands.
    sink.consume(maker.tick(4, clock.now(), tuple(fake.events)))
    sink.stop()
    assert sink.wait_idle()
    assert sink.finished == [tmp_path / "first.mcap", tmp_path / "b.mcap"]
    assert fake.events[-1].kind == "record.stop" and fake.events[-1].data == {"take": "b"}
    hud.feed(fake.events[-1:])
    assert not hud.recording and hud.take == "b"
    kinds = [(e["kind"], e["data"].get("take")) for e in read_take(sink.finished[1]).events]
    assert kinds[0] == ("record.start", "b") and kinds[-1] == ("record.stop", "b")
    assert sum(k == "record.start" for k, _ in kinds) == 1
    sink.close()


def test_a_write_error_announces_the_stop(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    sink, fake, maker, clock = _sink(tmp_path)
    sink.record("doomed")
    sink.consume(maker.tick(0, clock.now()))
    assert sink.wait_idle()
    from puppet.take import writer as wmod

    def disk_full(self: object, *a: object, **k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(wmod.TakeWriter, "solved", disk_full)
    sink.consume(maker.tick(1, clock.now()))
    assert sink.wait_idle()
    stops = [e for e in fake.events if e.kind == "record.stop"]
    assert (
        len(stops) == 1 and stops[0].data["take"] == "doomed" and "space" in stops[0].data["error"]
    )
    sink.close()
    monkeypatch.undo()

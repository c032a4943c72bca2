"""Live interop figures: VMC out and in, OSC and MIDI in, Foxglove live. Loopback only.

Keys (``puppet bench interop --json``):

* ``vmc_rate_hz`` — datagram frames a receiver gets per second from a 60 Hz
  VMC output fed by a 250 Hz loop (target 60.0 ± 0.3);
  ``vmc_tick_to_datagram_us_p99`` — from the tick's hand-over to the last
  datagram of its frame sent (target ≤ 1000); ``vmc_cpu_share`` — the sender
  stream's CPU time over wall time, for a 55-bone humanoid (a receiver in
  another process); ``vmc_send_floor_us_p50|p99``: only the sendto calls of
  the same datagrams from the same loop (the machine's part);
  ``vmc_rt_tick_to_datagram_us_p50|p99``: the loop at SCHED_FIFO.
* ``e2e_device_to_vmc_us_p50`` / ``_p99`` — through the whole daemon: a mock
  DualShock 4 report that turns the head (right stick) is written at t0, and
  a receiver in another process gets the first VMC frame whose ``Head`` shows
  it at t1 (demo rig, 250 Hz loop, 60 Hz stream); the split:
  ``e2e_device_to_sample_us_p50`` (report to the HID driver's sample), ``e2e_sample_to_tick_us_p50`` (to the
  tick that used it), ``e2e_tick_to_datagram_us_p50`` (to the receiver: mostly
  the wait for the stream's next deadline). ``_1khz`` keys: a 1 kHz loop and a
  250 Hz stream.
* ``vmc_in_datagram_to_sample_us_p99`` — a 20-bone VMC frame sent to the
  ``vmc`` driver until its samples are returned (target ≤ 1000);
  ``vmc_in_floor_us_p50|p99``: the same frames to a plain Python reader
  (``select``, ``recv``, a timestamp) in the same run; ``vmc_in_rt_…``: both
  readers at SCHED_FIFO (as readers run beside a real-time loop).
* ``osc_in_messages_per_s`` — OSC messages (bundles of 16) from another
  process through the ``osc`` driver; ``osc_in_loop_lateness_us_p99`` beside
  ``osc_in_baseline_lateness_us_p99``: a 1 kHz loop's lateness with and
  without that traffic; ``osc_in_sender_only_lateness_us_p99``: the traffic
  sent to a socket nobody reads (the machine's part); ``osc_in_rt_…``: the
  same two at SCHED_FIFO (-1 where not granted), which other processes
  cannot delay: what is left is this process's threads (the GIL).
* ``midi_in_messages_per_s`` — control changes through the mock backend's
  socket and the ``midi`` driver.
* ``foxglove_cpu_share`` — the Foxglove output's thread at 60 Hz for 55
  joints with a subscribed client; ``foxglove_lateness_ratio``: a 250 Hz
  loop's lateness p99 with it over without it (target ≤ 1.2), a viewer in
  another process subscribed; ``foxglove_rt_…``: both at SCHED_FIFO.
"""

from __future__ import annotations

import contextlib
import os
import select
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from puppet.clock import MONOTONIC
from puppet.config import from_dict
from puppet.humanoid import HUMAN_BONES, HUMAN_PARENT
from puppet.loop import FixedRateLoop
from puppet.pipeline import Pipeline
from puppet.sink import SinkContext, Tick

REPO = Path(__file__).resolve().parent.parent


def humanoid_config() -> dict[str, Any]:
    """A 55-bone humanoid named like Unity's bones (so it maps onto itself)."""
    joints = []
    for bone in HUMAN_BONES:
        parent = HUMAN_PARENT[bone]
        side = -1.0 if bone.startswith("Right") else 1.0
        if bone == "Hips":
            offset = [0.0, 1.0, 0.0]
        elif "Leg" in bone or "Foot" in bone or "Toes" in bone:
            offset = [0.1 * side if bone.endswith("UpperLeg") else 0.0, -0.4, 0.0]
        elif bone.startswith(("Left", "Right")) and "Eye" not in bone:
            offset = [0.12 * side, 0.0, 0.0]
        else:
            offset = [0.0, 0.12, 0.0]
        j: dict[str, Any] = {"name": bone, "kind": "ball", "offset": offset}
        if parent:
            j["parent"] = parent
        joints.append(j)
    return {"rig": {"joints": joints}}


def _ctx(pipe: Pipeline) -> SinkContext:
    return SinkContext(
        pipe.skeleton, pipe.channels.names, pipe.mapping.names, pipe.config, lambda cb: None
    )


def _us(values: list[float] | np.ndarray, p: float) -> float:
    return round(float(np.percentile(np.asarray(values) * 1e6, p)), 1) if len(values) else -1.0


def _moving(pipe: Pipeline) -> Any:
    """A tick function that moves every dof a little, as a live puppet does."""

    def step(now: float) -> Tick:
        tick = pipe.step(now)
        pipe.pose.q[:] = 0.3 * np.sin(now + np.arange(len(pipe.pose.q)))
        pipe.fk.compute(pipe.pose)
        return tick

    return step


# -- VMC out -------------------------------------------------------------------


_FRAME_RECEIVER = r"""
import socket, sys, time
# a receiver in its own process (as VSeeFace is): the time each frame's first datagram came
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
print(s.getsockname()[1], flush=True)
s.settimeout(float(sys.argv[1]))
frames = []
try:
    while True:
        d = s.recv(65536)
        if b"/VMC/Ext/OK" in d[:64]:
            frames.append(time.perf_counter())
except TimeoutError:
    pass
print(" ".join(map(repr, frames)))
"""


def _frame_receiver() -> tuple[subprocess.Popen[str], str]:
    receiver = subprocess.Popen(
        [sys.executable, "-c", _FRAME_RECEIVER, "1.0"], stdout=subprocess.PIPE, text=True
    )
    assert receiver.stdout is not None
    return receiver, f"127.0.0.1:{int(receiver.stdout.readline())}"


def vmc_out(seconds: float) -> dict[str, float]:
    out = _vmc_out(seconds, realtime=False)
    rt = _vmc_out(seconds / 2, realtime=True)
    if rt["vmc_tick_to_datagram_us_p99"] >= 0:
        out["vmc_rt_tick_to_datagram_us_p99"] = rt["vmc_tick_to_datagram_us_p99"]
        out["vmc_rt_tick_to_datagram_us_p50"] = rt["vmc_tick_to_datagram_us_p50"]
    return out


def _vmc_out(seconds: float, realtime: bool) -> dict[str, float]:
    """``realtime``: the loop at SCHED_FIFO (where granted), so the machine's other
    processes do not preempt the frame's encoding and sending."""
    from puppet.outputs.vmc import VmcOptions, VmcOutput

    pipe = Pipeline(from_dict(humanoid_config(), Path("humanoid.toml")))
    receiver, dest = _frame_receiver()
    out = VmcOutput("bench", VmcOptions(destinations=(dest,), preset="none"), MONOTONIC)
    out.start(_ctx(pipe))
    step = _moving(pipe)
    loop = FixedRateLoop(
        lambda now: out.consume(step(now)), 250.0, realtime_priority=10 if realtime else None
    )
    loop.start()
    time.sleep(seconds)
    loop.stop()
    cpu = out.cpu_s
    frame = out.frame
    out.close()
    frames = [float(t) for t in receiver.communicate()[0].split()]
    if realtime:
        latency = list(out.latency_s) if loop.realtime else []
        return {
            "vmc_tick_to_datagram_us_p99": _us(latency, 99),
            "vmc_tick_to_datagram_us_p50": _us(latency, 50),
        }
    span = frames[-1] - frames[0] if len(frames) > 1 else 0.0
    return {
        "vmc_rate_hz": round((len(frames) - 1) / span, 2) if span else 0.0,
        "vmc_tick_to_datagram_us_p99": _us(list(out.latency_s), 99),
        "vmc_tick_to_datagram_us_p50": _us(list(out.latency_s), 50),
        "vmc_cpu_share": round(cpu / seconds, 4),
        "vmc_bones": len(frame.bones) if frame else 0,
        **_vmc_send_floor(pipe, seconds),
    }


def _vmc_send_floor(pipe: Pipeline, seconds: float) -> dict[str, float]:
    """The machine's part of ``vmc_tick_to_datagram``: the same frame's datagrams, encoded
    once, sent from the same loop on the same schedule (only the sendto calls timed)."""
    from puppet.outputs.vmc import VmcFrame, VmcOptions

    receiver, dest = _frame_receiver()
    host, port = dest.split(":")
    dgrams = VmcFrame(pipe.skeleton, VmcOptions(preset="none")).datagrams(pipe.step(0.0))
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    tx.setblocking(False)
    step = _moving(pipe)
    took: list[float] = []
    every = round(250 / 60)

    def tick(now: float) -> None:
        step(now)
        if loop.stats.ticks % every == 0:
            t0 = time.perf_counter()
            for d in dgrams:
                tx.sendto(d, (host, int(port)))
            took.append(time.perf_counter() - t0)

    loop = FixedRateLoop(tick, 250.0)
    loop.start()
    time.sleep(seconds)
    loop.stop()
    tx.close()
    receiver.communicate()
    return {"vmc_send_floor_us_p99": _us(took, 99), "vmc_send_floor_us_p50": _us(took, 50)}


# -- end to end ------------------------------------------------------------------

_RECEIVER = r"""
import socket, struct, sys, time
# only the Head's rotation, read straight from the bytes: a receiver that keeps up at any rate
HEAD = b"/VMC/Ext/Bone/Pos\0\0\0,sfffffff\0\0\0Head\0\0\0\0"
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", 0))
print(s.getsockname()[1], flush=True)
s.settimeout(float(sys.argv[1]))
last = None
try:
    while True:
        d = s.recv(65536)
        t = time.perf_counter()
        at = d.find(HEAD)
        if at >= 0:
            qz = struct.unpack_from(">7f", d, at + len(HEAD))[5]
            if last is None or abs(qz - last) > 1e-4:
                print(t, qz, flush=True)
            last = qz
except TimeoutError:
    pass
"""


def _e2e_config(port: int, loop_hz: float, out_hz: float) -> dict[str, Any]:
    import tomllib

    demo = tomllib.loads((REPO / "configs" / "demo.toml").read_text())
    return {
        "daemon": {"rate_hz": loop_hz, "status": "off"},
        "rig": demo["rig"],
        # a DualShock 4 on the HID mock; the bench stops its player and writes the reports
        "mocks": [{"name": "pad", "kind": "hid", "options": {"device": "ds4"}}],
        "devices": [{"name": "pad0", "driver": "hid", "options": {"path": "mock:pad"}}],
        "bindings": [
            {
                "target": "head.z",
                "channel": "pad0/right_x",
                "calibrate": {"in_min": -1, "in_max": 1, "out_min": -25, "out_max": 25},
            }
        ],
        "outputs": [
            {
                "name": "vmc",
                "kind": "vmc",
                "options": {"destinations": [f"127.0.0.1:{port}"], "rate_hz": out_hz},
            }
        ],
    }


def _stick_reports() -> tuple[bytes, bytes]:
    """DS4 input reports with the right stick at +0.8 and at −0.8."""
    from puppet.mocks.hid.player import Wave, load_any, script_events

    rec = load_any("ds4")
    return tuple(  # type: ignore[return-value]
        next(script_events(rec, {"right_x": Wave(shape="constant", offset=v)}, 250.0))[1]
        for v in (0.8, -0.8)
    )


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = int(s.getsockname()[1])
    s.close()
    return port


def e2e(steps: int, loop_hz: float, out_hz: float) -> dict[str, float]:
    from puppet.daemon import Daemon

    receiver = subprocess.Popen(
        [sys.executable, "-c", _RECEIVER, "3.0"], stdout=subprocess.PIPE, text=True
    )
    assert receiver.stdout is not None
    port = int(receiver.stdout.readline())
    config = from_dict(_e2e_config(port, loop_hz, out_hz), REPO / "configs" / "e2e.toml")
    daemon = Daemon(config)
    arrivals: list[float] = []
    daemon.add_raw_tap(
        lambda dev, samples: arrivals.extend(
            s.receive_time for s in samples if s.channel == "pad0/right_x"
        )
    )
    ticks: list[tuple[float, float]] = []  # (tick time, stick value seen)

    class Watch:
        name = "watch"

        def start(self, ctx: SinkContext) -> None:
            self.ctx = ctx
            self.index = -1

        def consume(self, tick: Tick) -> None:
            if self.index < 0:
                names = self.ctx.channel_names()
                if "pad0/right_x" not in names:
                    return
                self.index = names.index("pad0/right_x")
            if self.index < len(tick.channels):
                v = float(tick.channels[self.index])
                if not ticks or ticks[-1][1] != v:
                    ticks.append((tick.time, v))

        def close(self) -> None:
            pass

    daemon.add_sink(Watch())
    daemon.start()
    reports = _stick_reports()
    mock = dict(daemon._mocks)["pad"]
    mock.player.stop()  # from here on, the bench is the gamepad
    pad = mock.endpoint.device
    sent: list[float] = []
    try:
        time.sleep(0.5)
        for k in range(steps):
            time.sleep(0.08 + 0.02 * np.random.default_rng(k).random())  # off the loop's grid
            sent.append(time.perf_counter())
            pad.push(reports[k % 2])
        time.sleep(0.3)
    finally:
        daemon.stop()
    lines = [tuple(map(float, line.split())) for line in receiver.communicate()[0].splitlines()]
    received = [(t, qz) for t, qz in lines]
    total, dev, tick_wait, out = [], [], [], []
    for t0 in sent:
        before = [qz for t, qz in received if t < t0]
        after = [(t, qz) for t, qz in received if t >= t0]
        if not before or not after:
            continue
        moved = next((t for t, qz in after if abs(qz - before[-1]) > 0.05), None)
        arrival = next((a for a in arrivals if a >= t0), None)
        tick = next((t for t, v in ticks if t >= (arrival or t0)), None)
        if moved is None or arrival is None or tick is None:
            continue
        total.append(moved - t0)
        dev.append(arrival - t0)
        tick_wait.append(tick - arrival)
        out.append(moved - tick)
    tag = "" if loop_hz == 250 else "_1khz"
    return {
        f"e2e_device_to_vmc_us_p50{tag}": _us(total, 50),
        f"e2e_device_to_vmc_us_p99{tag}": _us(total, 99),
        f"e2e_device_to_sample_us_p50{tag}": _us(dev, 50),
        f"e2e_sample_to_tick_us_p50{tag}": _us(tick_wait, 50),
        f"e2e_tick_to_datagram_us_p50{tag}": _us(out, 50),
        f"e2e_steps{tag}": len(total),
    }


# -- VMC in, OSC in, MIDI in ---------------------------------------------------------


def vmc_in(frames: int) -> dict[str, float]:
    """The driver's latency beside the machine's: the same frames, sent the same way,
    to a plain Python reader (``select``, ``recv``, a timestamp) in the same run."""
    from puppet.config import load
    from puppet.drivers.vmc.driver import VmcDriver, VmcInOptions
    from puppet.outputs.vmc import VmcFrame, VmcOptions

    pipe = Pipeline(load())
    encoder = VmcFrame(pipe.skeleton, VmcOptions(blend_map={"seq": "sig/x"}))
    tick = pipe.step(time.perf_counter())
    encoder._channel_index["sig/x"] = 0
    encoded = []  # before the clock starts: a performer encodes in its own process
    for k in range(1, frames):
        tick.channels = np.array([k / frames])
        encoded.append(encoder.datagrams(tick))

    driver = VmcDriver("vmc", VmcInOptions(listen="127.0.0.1:0"), MONOTONIC)
    driver.open()

    def through_driver(got: list[float]) -> None:
        for s in driver.read(0.05):
            if s.channel == "vmc/blend/seq":
                got.append(time.perf_counter())

    lat = _vmc_in_run(encoded, driver.listener.address[1], through_driver)
    rt_lat = _vmc_in_run(encoded[:200], driver.listener.address[1], through_driver, realtime=True)
    driver.close()
    floor_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    floor_sock.bind(("127.0.0.1", 0))
    floor_sock.setblocking(False)
    per_frame, counted = len(encoded[0]), [0]

    def plain(got: list[float]) -> None:
        if not select.select([floor_sock], [], [], 0.05)[0]:
            return
        while True:
            try:
                floor_sock.recv(65536)
            except BlockingIOError:
                return
            counted[0] += 1
            if counted[0] % per_frame == 0:
                got.append(time.perf_counter())

    floor = _vmc_in_run(encoded, floor_sock.getsockname()[1], plain)
    rt_floor = _vmc_in_run(encoded[:200], floor_sock.getsockname()[1], plain, realtime=True)
    floor_sock.close()
    return {
        "vmc_in_datagram_to_sample_us_p99": _us(lat, 99),
        "vmc_in_datagram_to_sample_us_p50": _us(lat, 50),
        "vmc_in_frames": len(lat),
        "vmc_in_floor_us_p99": _us(floor, 99),
        "vmc_in_floor_us_p50": _us(floor, 50),
        # the reader at SCHED_FIFO (where granted), as beside a real-time loop
        "vmc_in_rt_datagram_to_sample_us_p99": _us(rt_lat, 99),
        "vmc_in_rt_floor_us_p99": _us(rt_floor, 99),
    }


def _vmc_in_run(
    encoded: list[list[bytes]], port: int, read: Any, realtime: bool = False
) -> list[float]:
    """Send each frame 10 ms apart; ``read(got)`` appends the time a frame was complete."""
    got: list[float] = []
    done = threading.Event()

    def reader() -> None:
        if realtime:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(9))
            except (AttributeError, OSError):
                return  # not granted: no figure
        while not done.is_set():
            read(got)

    thread = threading.Thread(target=reader, daemon=True)
    thread.start()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sent = []
    for dgrams in encoded:
        time.sleep(0.01)
        sent.append(time.perf_counter())
        for d in dgrams:
            tx.sendto(d, ("127.0.0.1", port))
    time.sleep(0.2)
    done.set()
    thread.join()
    tx.close()
    # each frame's completion is the first one after it was sent (and before the next)
    out, at = [], 0
    for k, t0 in enumerate(sent):
        t1 = sent[k + 1] if k + 1 < len(sent) else float("inf")
        while at < len(got) and got[at] < t0:
            at += 1
        if at < len(got) and got[at] < t1:
            out.append(got[at] - t0)
    return out


_OSC_SENDER = r"""
import socket, sys, time
port, rate, seconds, hexdata = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
data = bytes.fromhex(hexdata)
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 1 << 20)
period, t = 1.0 / rate, time.perf_counter()
end = t + seconds
n = 0
while t < end:
    s.sendto(data, ("127.0.0.1", port)); n += 1
    t += period
    ahead = t - time.perf_counter()
    if ahead > 0:  # sleeps, as a sender on another machine costs this one nothing
        time.sleep(ahead)
print(n)
"""


def _lateness_p99(seconds: float, realtime: bool = False) -> float:
    """A 1 kHz loop's lateness p99 (µs); ``realtime``: at SCHED_FIFO, so the machine's
    other processes do not delay its wake-ups and what is left is this process's
    threads (the GIL); -1 where that priority is not granted."""
    loop = FixedRateLoop(lambda now: None, 1000.0, realtime_priority=10 if realtime else None)
    loop.start()
    time.sleep(seconds)
    loop.stop()
    if realtime and not loop.realtime:
        return -1.0
    return round(loop.stats.lateness.percentile(99) * 1e6, 1)


def _both_lateness(seconds: float) -> tuple[float, float]:
    return _lateness_p99(seconds / 2), _lateness_p99(seconds / 2, realtime=True)


def osc_in(seconds: float) -> dict[str, float]:
    """Lateness with the traffic read by the driver, beside no traffic (the baseline) and
    the same traffic sent to a socket nobody reads (the machine's part: the sender)."""
    from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
    from pythonosc.osc_message_builder import OscMessageBuilder

    from puppet.drivers.osc.driver import OscDriver, OscInOptions

    per = 16
    bundle = OscBundleBuilder(IMMEDIATELY)
    for i in range(per):
        m = OscMessageBuilder(f"/fader/{i}")
        m.add_arg(0.5)
        bundle.add_content(m.build())
    data = bundle.build().dgram
    target = 25_000 / per  # datagrams per second

    def flood(port: int) -> subprocess.Popen[str]:
        return subprocess.Popen(
            [sys.executable, "-c", _OSC_SENDER, str(port), str(target), str(seconds), data.hex()],
            stdout=subprocess.PIPE,
            text=True,
        )

    baseline, rt_baseline = _both_lateness(seconds)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sender = flood(sink.getsockname()[1])
    time.sleep(0.2)
    sender_only = _lateness_p99(seconds - 0.4)
    sender.communicate()
    sink.close()

    driver = OscDriver("osc", OscInOptions(listen="127.0.0.1:0"), MONOTONIC)
    driver.open()
    count = 0
    done = threading.Event()
    first = last = 0.0

    def read() -> None:
        nonlocal count, first, last
        while not done.is_set():
            got = driver.read(0.05)
            if got:
                last = time.perf_counter()
                first = first or last
                count += len(got)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    sender = flood(driver.listener.address[1])
    time.sleep(0.2)
    loaded, rt_loaded = _both_lateness(seconds - 0.4)
    sent = int(sender.communicate()[0]) * per
    time.sleep(0.2)
    done.set()
    reader.join()
    driver.close()
    return {
        "osc_in_messages_per_s": round(count / (last - first)) if last > first else 0,
        "osc_in_messages_received_share": round(count / sent, 3) if sent else 0.0,
        "osc_in_loop_lateness_us_p99": loaded,
        "osc_in_baseline_lateness_us_p99": baseline,
        "osc_in_sender_only_lateness_us_p99": sender_only,
        "osc_in_rt_loop_lateness_us_p99": rt_loaded,
        "osc_in_rt_baseline_lateness_us_p99": rt_baseline,
    }


def midi_in(messages: int) -> dict[str, float]:
    import mido

    from puppet.drivers.midi.driver import MidiDriver, MidiOptions
    from puppet.mocks.midi.device import MidiDeviceMock, MidiMockOptions

    with tempfile.TemporaryDirectory() as folder:
        os.environ["PUPPET_MIDI_DIR"] = folder
        mock = MidiDeviceMock("bench", MidiMockOptions(port="bench faders", rate_hz=0))
        mock.start()
        driver = MidiDriver(
            "midi", MidiOptions(port="bench", backend="puppet.mocks.midi.backend"), MONOTONIC
        )
        driver.open()
        while not mock.connected:
            time.sleep(0.01)
        burst = [
            mido.Message("control_change", control=k % 8, value=k % 128) for k in range(messages)
        ]
        t0 = time.perf_counter()
        mock.send(burst)
        count, end = 0, time.monotonic() + 30
        while count < messages and time.monotonic() < end:
            count += len(driver.read(0.1))
        elapsed = time.perf_counter() - t0
        driver.close()
        mock.stop()
        del os.environ["PUPPET_MIDI_DIR"]
    return {"midi_in_messages_per_s": round(count / elapsed)}


# -- Foxglove --------------------------------------------------------------------------


_FOXGLOVE_CLIENT = r"""
import json, sys, time
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect
# a viewer in its own process (as Foxglove is): subscribes to every channel, takes what comes
port, seconds = int(sys.argv[1]), float(sys.argv[2])
end, got = time.monotonic() + seconds, 0
try:
    with connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"]) as ws:
        while time.monotonic() < end:
            try:
                frame = ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    subs = [{"id": c["id"], "channelId": c["id"]} for c in msg["channels"]]
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            else:
                got += 1
except ConnectionClosed:
    pass
print(got)
"""


def foxglove(seconds: float) -> dict[str, float]:
    from puppet.outputs.foxglove import FoxgloveOptions, FoxgloveOutput

    def run(with_output: bool, realtime: bool) -> tuple[float, float, int]:
        pipe = Pipeline(from_dict(humanoid_config(), Path("humanoid.toml")))
        step = _moving(pipe)
        out = client = None
        if with_output:
            out = FoxgloveOutput("bench", FoxgloveOptions(port=0), MONOTONIC)
            out.start(_ctx(pipe))
            client = subprocess.Popen(
                [sys.executable, "-c", _FOXGLOVE_CLIENT, str(out.port), str(seconds + 1.0)],
                stdout=subprocess.PIPE,
                text=True,
            )
            time.sleep(0.5)  # connected and subscribed
        consume = out.consume if out is not None else (lambda tick: None)
        loop = FixedRateLoop(
            lambda now: consume(step(now)), 250.0, realtime_priority=10 if realtime else None
        )
        loop.start()
        time.sleep(seconds)
        loop.stop()
        cpu = out.cpu_s if out is not None else 0.0
        got = 0
        if out is not None and client is not None:
            out.close()
            got = int(client.communicate()[0] or 0)
        if realtime and not loop.realtime:
            return -1.0, 0.0, got
        return loop.stats.lateness.percentile(99) * 1e6, cpu / seconds, got

    without, _, _ = run(False, False)
    with_it, share, got = run(True, False)
    rt_without, _, _ = run(False, True)
    rt_with, _, _ = run(True, True)
    return {
        "foxglove_cpu_share": round(share, 4),
        "foxglove_loop_lateness_us_p99": round(with_it, 1),
        "foxglove_baseline_lateness_us_p99": round(without, 1),
        "foxglove_lateness_ratio": round(with_it / without, 2) if without else 0.0,
        "foxglove_rt_loop_lateness_us_p99": round(rt_with, 1),
        "foxglove_rt_baseline_lateness_us_p99": round(rt_without, 1),
        "foxglove_messages_received": got,
    }


def run(quick: bool = False) -> dict[str, float | int]:
    seconds = 1.5 if quick else 5.0
    out: dict[str, float | int] = {}
    out.update(vmc_out(seconds))
    out.update(e2e(12 if quick else 40, 250.0, 60.0))
    out.update(e2e(12 if quick else 40, 1000.0, 250.0))
    out.update(vmc_in(100 if quick else 400))
    out.update(osc_in(seconds))
    out.update(midi_in(5000 if quick else 20000))
    with contextlib.suppress(ImportError):  # no foxglove-sdk or websockets: the rest stands
        out.update(foxglove(seconds))
    return out

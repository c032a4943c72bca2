"""A host that falls behind its slcan adapter (a loaded machine, a stalled thread).

The adapter then has a backlog: the driver's read must still return within its
timeout (a count bound alone let one read drain for seconds), keep the frames
it got before a bad line, and the emulated adapter must drop whole frames as a
real one does, never put half a line on the wire.
"""

from __future__ import annotations

import os
import re
import time
from typing import Any

import can
import pytest
from can_helpers import collect, has, imu_table, make_driver, wait_for

from puppet.drivers.can.link import MAX_BATCH, BusLink
from puppet.mocks.can.server import CanNodeMock
from puppet.mocks.can.transports import SlcanTransport

LINE = re.compile(rb"t[0-9A-F]{3}[0-8](?:[0-9A-F]{2})*")


class EndlessBus:
    """A python-can bus that always has another frame, each after ``per_frame_s``,
    the way an slcan port with a backlog reads; frame ``fail_at`` is a bad line."""

    def __init__(self, per_frame_s: float = 0.001, fail_at: int = 0) -> None:
        self.per_frame_s = per_frame_s
        self.fail_at = fail_at
        self.calls = 0

    def recv(self, timeout: float | None = None) -> can.Message:
        self.calls += 1
        if self.calls == self.fail_at:
            raise ValueError("non-hexadecimal number found in fromhex() arg at position 1")
        time.sleep(self.per_frame_s)
        return can.Message(arbitration_id=0x100, data=[self.calls % 256])

    def shutdown(self) -> None:
        pass


def test_a_read_with_a_backlog_returns_within_its_timeout() -> None:
    bus = EndlessBus()
    link = BusLink(bus)
    t0 = time.monotonic()
    frames = link.drain(0.05)
    elapsed = time.monotonic() - t0
    # Bounded by the count alone this read took MAX_BATCH frames: over 8 s here.
    assert elapsed < MAX_BATCH * bus.per_frame_s / 4, elapsed
    assert 0 < len(frames) < MAX_BATCH
    assert not link.failed.is_set()
    more = link.drain(0.05)  # the rest waits for the next read, in order
    assert more and more[0].data[0] == (frames[-1].data[0] + 1) % 256


def test_frames_read_before_a_bad_line_are_kept() -> None:
    link = BusLink(EndlessBus(per_frame_s=0.0, fail_at=4))
    frames = link.drain(0.05)
    assert [f.data[0] for f in frames] == [1, 2, 3]
    assert link.failed.is_set() and isinstance(link.failure, ValueError)
    assert link.drain(0.05) == []  # a failed link reads nothing until re-created


def _read_all(fd: int) -> bytes:
    out = b""
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            return out
        if not chunk:
            return out
        out += chunk


def test_the_adapter_drops_whole_frames_never_half_a_line() -> None:
    adapter = SlcanTransport("backlog-unit")
    link = adapter.start()
    host = os.open(link, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        os.write(host, b"O\r")
        assert wait_for(lambda: (adapter.received(), adapter.is_open)[1])
        sent = 0
        while sum(adapter.dropped.values()) < 50:  # nobody reads: the pty fills up
            adapter.send((0x101 + sent % 3, False, bytes(range(sent % 9))))
            sent += 1
        assert set(adapter.dropped) <= {0x101, 0x102, 0x103}
        wire = _read_all(host)
        adapter.send((0x101, False, b"\x01"))  # room again: the held-back rest goes first
        wire += _read_all(host)
    finally:
        os.close(host)
        adapter.stop()
    lines = wire.split(b"\r")
    assert lines[0] == b"" and lines[-1] == b""  # the reply to "O", then whole lines
    frames = lines[1:-1]
    assert all(LINE.fullmatch(line) for line in frames), [
        f for f in frames if not LINE.fullmatch(f)
    ]
    assert len(frames) == sent + 1 - sum(adapter.dropped.values())


@pytest.mark.slow
def test_after_a_host_stall_frames_flow_without_a_bus_restart(can_mock: Any) -> None:
    # 1 kHz IMU and six encoders: a host that stops reading fills the pty quickly.
    mock: CanNodeMock = can_mock(transport="slcan")
    adapter = mock.transport
    assert isinstance(adapter, SlcanTransport)
    driver = make_driver(imu_table(mock))
    driver.open()
    try:
        assert "imu/imu_orientation/roll" in collect(driver, has("imu/imu_orientation/roll"))
        # The host stalls (not reading) until the adapter has to drop frames.
        assert wait_for(lambda: sum(adapter.dropped.values()) > 20)
        mark = driver.frames
        collect(driver, lambda _: driver.frames > mark + 2000)
        assert driver.frames > mark + 2000
        link = driver._link
        assert link is not None
        assert not link.failed.is_set(), link.failure
    finally:
        driver.close()
    assert driver.restarts == 0  # no garbled line, so no bus re-creation
    assert driver.drops > 0  # the counters show the frames the adapter dropped ...
    assert all(spec.drops <= adapter.dropped[spec.frame_id] for spec in driver.specs())

"""The status display renders devices, loop stats and bindings; keys post events."""

from __future__ import annotations

import io
import time

from puppet.config import load
from puppet.daemon import Daemon
from puppet.status import StatusDisplay


def test_screen_and_line_show_devices_stats_and_bindings() -> None:
    daemon = Daemon(load())
    daemon.start()
    try:
        time.sleep(0.6)
        display = StatusDisplay(daemon, mode="log", out=io.StringIO())
        screen = display.screen()
        line = display.line(1.0)
    finally:
        daemon.stop()
    assert "sig" in screen and "ok" in screen and "head.y" in screen and "lateness" in screen
    assert "sig=ok" in line and "Hz" in line


def test_keys_post_record_and_marker_events() -> None:
    daemon = Daemon(load())
    quit_called = []
    display = StatusDisplay(
        daemon, mode="log", out=io.StringIO(), on_quit=lambda: quit_called.append(1)
    )
    display.handle_key("r")
    display.handle_key("m")
    display.handle_key("q")
    tick = daemon.pipeline.step(daemon.clock.now())
    assert [e.kind for e in tick.events] == ["record.toggle", "marker"]
    assert quit_called == [1]
    assert daemon.pipeline.step(daemon.clock.now()).events == ()

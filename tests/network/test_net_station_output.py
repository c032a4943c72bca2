"""The station output's other keys: health (JSON, on change and periodically), events, targets."""

from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import Any

import pytest

from puppet.config import load
from puppet.daemon import Daemon
from puppet.network import keys
from puppet.network.codec import Decoder
from puppet.network.section import NetworkSection
from puppet.network.session import close_session, open_session
from puppet.sink import Event
from tests.network.net_helpers import RIG, free_port, until

pytestmark = pytest.mark.slow


def test_health_events_and_targets_reach_a_listener(tmp_path: Path) -> None:
    port = free_port()
    config = tmp_path / "station.toml"
    config.write_text(
        RIG
        + f"""
[network]
stage = "show1"
station = "face"
connect = ["tcp/127.0.0.1:{port}"]
[[devices]]
name = "sig"
driver = "signal"
[devices.options]
channels = [{{ name = "jaw", kind = "sine" }}]
[[bindings]]
channel = "sig/jaw"
target = "root.x"
[[outputs]]
name = "net"
kind = "station"
[outputs.options]
targets = true
health_period_s = 0.2
"""
    )
    got: dict[str, list[Any]] = {"health": [], "events": [], "targets": []}
    lock = threading.Lock()
    listener = open_session(NetworkSection(stage="show1", port=port))

    def keep(kind: str) -> Any:
        def on(sample: Any) -> None:
            with lock:
                got[kind].append(sample.payload.to_bytes())

        return on

    subs = [listener.declare_subscriber(getattr(keys, k)("show1", "face"), keep(k)) for k in got]
    daemon = Daemon(load(config))
    daemon.start()
    try:
        until(lambda: len(got["health"]) >= 3 and got["targets"], 15, "health and targets")
        daemon.post_event(Event("marker", daemon.clock.now(), {"label": "take 3"}))
        until(lambda: got["events"], 5, "the marker event")
    finally:
        daemon.stop()
        for sub in subs:
            sub.undeclare()
        close_session(listener)
    health = json.loads(got["health"][-1])
    assert health["devices"][0]["name"] == "sig" and "health" in health["devices"][0]
    events = [e for raw in got["events"] for e in json.loads(raw)]
    assert any(e["kind"] == "marker" and e["data"]["label"] == "take 3" for e in events)
    decoder = Decoder()
    batches = [decoder.decode(raw) for raw in got["targets"][:1]]
    assert "root.x" in batches[0].names

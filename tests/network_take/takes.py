"""Takes recorded by hand (pipeline + recorder, no daemon): a local show and its stations.

Every station reads its own devices; the stage ticks its config; the local
take reads all the devices on one machine. Samples are fed before the tick
they precede, as a live daemon's reader threads would.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from puppet import registry
from puppet.channels import ChannelTable
from puppet.clock import ManualClock
from puppet.config import load
from puppet.driver import DriverBase
from puppet.pipeline import Pipeline
from puppet.sink import Event, SinkContext
from puppet.take.config import RecordSection
from puppet.take.recorder import RecorderSink
from puppet.types import Sample

RIG = """
[daemon]
rate_hz = 100

[rig]
name = "show"

[[rig.joints]]
name = "root"
kind = "ball"

[[rig.joints]]
name = "jaw"
parent = "root"
kind = "hinge"
axis = [1, 0, 0]
offset = [0, 1, 0]
limits = [[0, 30]]

[[rig.joints]]
name = "lid"
parent = "root"
kind = "hinge"
axis = [1, 0, 0]
offset = [0, 1.1, 0.1]
limits = [[0, 60]]

[[rig.joints]]
name = "arm"
parent = "root"
kind = "hinge"
axis = [0, 0, 1]
offset = [0.2, 0.8, 0]
limits = [[-90, 90]]
"""


def bindings(face: str, arms: str) -> str:
    """The show's bindings, with the channel prefixes of the face and arm devices."""
    return f"""
[[bindings]]
target = "jaw"
channel = "{face}/jaw"
calibrate = {{ in_min = 0.0, in_max = 1.0, out_min = 0.0, out_max = 30.0 }}
smoothing = {{ kind = "one_euro", min_cutoff = 1.0, beta = 0.1 }}

[[bindings]]
target = "lid"
channel = "{face}/blink"
calibrate = {{ in_min = 0.0, in_max = 1.0, out_min = 0.0, out_max = 60.0 }}
smoothing = {{ kind = "slew", max_rate = 600.0 }}

[[bindings]]
target = "arm"
channel = "{arms}/1/position"
unit = "rad"
smoothing = {{ kind = "ema", alpha = 0.3 }}

[[bindings]]
target = "root.y"
channel = "{arms}/2/position"
unit = "rad"
"""


def signal_device(name: str, channels: Sequence[str]) -> str:
    chans = ", ".join(f'{{ name = "{c}", kind = "sine" }}' for c in channels)
    return f"""
[[devices]]
name = "{name}"
driver = "signal"
[devices.options]
channels = [{chans}]
"""


PAD = ("jaw", "blink")
WALDO = ("1/position", "2/position")

LOCAL = RIG + signal_device("pad", PAD) + signal_device("waldo", WALDO) + bindings("pad", "waldo")
FACE = RIG + '\n[network]\nstage = "show1"\nstation = "face"\n' + signal_device("pad", PAD)
ARMS = RIG + '\n[network]\nstage = "show1"\nstation = "arms"\n' + signal_device("waldo", WALDO)
STAGE = (
    RIG
    + '\n[network]\nstage = "show1"\n'
    + '\n[[devices]]\nname = "face"\ndriver = "station"\n[devices.options]\nstation = "face"\n'
    + '\n[[devices]]\nname = "arms"\ndriver = "station"\n[devices.options]\nstation = "arms"\n'
    + bindings("face/pad", "arms/waldo")
)


@dataclass(frozen=True)
class StandInOptions:
    station: str = ""


class StationStandIn(DriverBase):
    """The stage's view of a station for config loading: its channels are known once open."""

    Options = StandInOptions

    def read(self, timeout: float) -> Sequence[Sample]:
        return []


def ensure_station_driver() -> None:
    """Use the real station driver when this tree has one, else the stand-in."""
    try:
        registry.load("driver", "station")
    except Exception:
        registry.BUILTINS["driver"]["station"] = f"{__name__}:StationStandIn"


def streams(duration: float = 1.5) -> dict[str, list[Sample]]:
    """Samples of the pad (120 Hz) and the waldo (250 Hz) in stage time, never on a tick."""
    rng = np.random.default_rng(3)
    out: dict[str, list[Sample]] = {"pad": [], "waldo": []}
    for k in range(int(duration * 120)):
        t = k / 120 + 0.0013
        jaw = 0.5 + 0.5 * math.sin(2 * math.pi * 0.7 * t) + rng.normal(0, 0.02)
        blink = 1.0 if (t % 1.0) < 0.12 else 0.0
        out["pad"] += [
            Sample("pad/jaw", jaw, t, t + 0.0004),
            Sample("pad/blink", blink, t, t + 0.0004),
        ]
    for k in range(int(duration * 250)):
        t = k / 250 + 0.0007
        out["waldo"] += [
            Sample("waldo/1/position", 0.8 * math.sin(2 * math.pi * 0.4 * t), None, t + 0.0002),
            Sample("waldo/2/position", 0.3 * math.cos(2 * math.pi * 0.25 * t), None, t + 0.0002),
        ]
    return out


def record(
    config_text: str,
    tmp: Path,
    name: str,
    feeds: dict[str, list[Sample]],
    *,
    ticks: Sequence[float],
    offset: float = 0.0,
    rename: dict[str, str] | None = None,
    events: Sequence[Event] = (),
    keep: float = 1.0,
) -> tuple[Path, np.ndarray]:
    """Run a pipeline of ``config_text`` over ``feeds`` and record a take ``name``.

    ``offset``: this machine's clock minus the stage's (times are shifted by it);
    ``rename``: device → prefix, as a stage's station driver renames channels;
    ``keep``: the share of samples that arrive (a lossy link drops the rest).
    """
    folder = tmp / name
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "config.toml"
    path.write_text(config_text)
    cfg = load(path)
    table = ChannelTable()
    live = Pipeline(cfg, table)
    taps: list[Any] = []
    ctx = SinkContext(
        skeleton=live.skeleton,
        channel_names=table.names,
        target_names=live.mapping.names,
        config=cfg,
        raw_tap=taps.append,
    )
    rec = RecorderSink("rec", RecordSection(dir=folder / "takes"), ManualClock(ticks[0] + offset))
    rec.start(ctx)
    rec.record("t1")
    rng = np.random.default_rng(11)
    batches: list[tuple[float, str, list[Sample]]] = []
    for device, samples in feeds.items():
        prefix = (rename or {}).get(device)
        for s in samples:  # one read batch per sample time
            if keep < 1.0 and rng.random() > keep:
                continue
            ch = s.channel if prefix is None else f"{prefix}/{s.channel}"
            moved = Sample(ch, s.value, s.device_time, s.receive_time + offset)
            if batches and batches[-1][1] == device and batches[-1][0] == moved.receive_time:
                batches[-1][2].append(moved)
            else:
                batches.append((moved.receive_time, device, [moved]))
    batches.sort(key=lambda b: b[0])
    q = []
    i = 0
    pending = list(events)
    for t in ticks:
        now = t + offset
        while i < len(batches) and batches[i][0] < now:
            _, device, samples = batches[i]
            with table.lock:
                table.update_many(samples)
                for tap in taps:
                    tap((rename or {}).get(device, device).split("/")[0], samples)
            i += 1
        for ev in [e for e in pending if e.time <= now]:
            live.post_event(ev)
            pending.remove(ev)
        tick = live.step(now)
        q.append(tick.q.copy())
        rec.consume(tick)
    rec.close()
    assert rec.finished and rec.drops == 0
    return rec.finished[0], np.array(q)

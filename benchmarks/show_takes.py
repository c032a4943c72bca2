"""A synthetic three-machine show take (stage, face and arms stations) for ``take merge``.

What a recorded show leaves, written straight with :class:`TakeWriter` (no
pipeline, so building it measures nothing): the face station's pad at 120 Hz
and the arms station's waldo at 250 Hz (two channels each, one read batch per
sample time), each station ticking its own rig at 100 Hz; the stage ticking
the show's rig at 100 Hz with the live copies of both stations' samples (90 %
arrive), and the station driver's clock estimates (4 Hz) of each. The arms
machine's clock runs 7.25 s ahead of the stage's; its take has the take
control's ``take.sync`` event. Deterministic: the same files every run.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from puppet.config import load
from puppet.take import format as fmt
from puppet.take.rigdata import skeleton_to_dict
from puppet.take.writer import TakeWriter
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
name = "arm"
parent = "root"
kind = "hinge"
axis = [0, 0, 1]
offset = [0.2, 0.8, 0]
limits = [[-90, 90]]
"""

BINDINGS = """
[[bindings]]
target = "jaw"
channel = "face/pad/jaw"
calibrate = { in_min = 0.0, in_max = 1.0, out_min = 0.0, out_max = 30.0 }

[[bindings]]
target = "arm"
channel = "arms/waldo/1/position"
unit = "rad"
"""


def _station_device(name: str) -> str:
    return (
        f'\n[[devices]]\nname = "{name}"\ndriver = "station"\n'
        f'[devices.options]\nstation = "{name}"\n'
    )


STAGE = RIG + '\n[network]\nstage = "show"\n' + _station_device("face") + _station_device("arms")
STAGE += BINDINGS
FACE = RIG + '\n[network]\nstage = "show"\nstation = "face"\n'
ARMS = RIG + '\n[network]\nstage = "show"\nstation = "arms"\n'
ARMS_OFFSET_S = 7.25  # the arms machine's clock − the stage's
RATES_HZ = {"face": 120.0, "arms": 250.0}
CHANNELS = {"face": ("pad/jaw", "pad/blink"), "arms": ("waldo/1/position", "waldo/2/position")}
TICK_HZ = 100.0
CLOCK_HZ = 4.0


class _Take:
    """One machine's take being written: its batches and ticks, merged in time order."""

    def __init__(self, folder: Path, name: str, config: str) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / "config.toml"
        path.write_text(config)
        sk = load(path).skeleton()
        header = {"config": config, "config_path": str(path), "rig": skeleton_to_dict(sk),
                  "dofs": list(sk.dof_names), "targets": ["jaw", "arm"], "start_time": 0.0,
                  "name": name, "software": fmt.software_version()}  # fmt: skip
        self.writer = TakeWriter(folder / f"{name}.mcap", header, skeleton=sk)
        self.n_dofs = len(sk.dof_names)
        self.batches: list[tuple[float, str, list[Sample]]] = []

    def finish(
        self, seconds: float, offset: float, events: list[tuple[float, str, dict[str, float]]]
    ) -> Path:
        w = self.writer
        self.batches.sort(key=lambda b: b[0])
        w.event(offset, "record.start", {"take": "t1"})
        for t, kind, data in events:
            w.event(t, kind, data)
        seq = b = 0
        channels: list[str] = []
        for k in range(int(seconds * TICK_HZ)):
            now = k / TICK_HZ + offset
            while b < len(self.batches) and self.batches[b][0] < now:
                _, device, samples = self.batches[b]
                w.raw(device, samples, seq)
                seq += len(samples)
                channels += [s.channel for s in samples if s.channel not in channels]
                b += 1
            phase = 2 * math.pi * 0.5 * (now - offset)
            q = np.sin(phase + np.arange(self.n_dofs)) * 0.3
            w.targets(now, q[:2], k)
            w.solved(now, q, k, seq, [], channels if k == 0 else None)
        w.event(seconds + offset, "record.stop", {"take": "t1"})
        return w.finish()


def show_takes(directory: Path, seconds: float = 15.0) -> list[Path]:
    """The stage's take and the two stations' (in that order), under ``directory``."""
    rng = np.random.default_rng(5)
    stage = _Take(directory / "stage", "t1", STAGE)
    own = {
        "face": _Take(directory / "face", "t1", FACE),
        "arms": _Take(directory / "arms", "t1", ARMS),
    }
    offsets = {"face": 0.0, "arms": ARMS_OFFSET_S}
    for station, rate in RATES_HZ.items():
        device = CHANNELS[station][0].split("/")[0]
        off = offsets[station]
        for k in range(int(seconds * rate)):
            t = k / rate + 0.0013
            values = (0.5 + 0.5 * math.sin(2 * math.pi * 0.7 * t), math.cos(2 * math.pi * 0.3 * t))
            dt = t if station == "face" else None
            local = [Sample(c, v, dt, t + off + 0.0004) for c, v in zip(CHANNELS[station], values)]
            own[station].batches.append((t + off + 0.0004, device, local))
            if rng.random() < 0.9:  # the live copy over the network, 1–3 ms later
                late = t + 0.001 + 0.002 * float(rng.random())
                live = [Sample(f"{station}/{s.channel}", s.value, dt, late) for s in local]
                stage.batches.append((late, station, live))
        for k in range(int(seconds * CLOCK_HZ)):
            t = k / CLOCK_HZ + 0.011
            stage.batches.append(
                (t, station, [Sample(f"{station}/clock/offset_us", -off * 1e6, None, t),
                              Sample(f"{station}/clock/rtt_us", 310.0, None, t)])
            )  # fmt: skip
    sync = (0.05 + ARMS_OFFSET_S, "take.sync", {"offset_s": ARMS_OFFSET_S, "rtt_s": 3e-4})
    return [
        stage.finish(seconds, 0.0, []),
        own["face"].finish(seconds, 0.0, []),
        own["arms"].finish(seconds, ARMS_OFFSET_S, [sync]),
    ]

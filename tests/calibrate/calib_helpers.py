"""Configs and a hand that moves the mocks through their control files, for the calibrate tests."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import pexpect

ROOT = Path(__file__).resolve().parents[2]
RIG = ROOT / "configs" / "demo.toml"

PAD = """# my puppet: a pad on the head   (a comment the calibration must keep)
[daemon]
rate_hz = 100

[rig]
file = "{rig}"   # the demo skeleton

[[mocks]]
name = "pad"
kind = "hid"
[mocks.options]
device = "ds4"
rate_hz = 200
control = "{control}"

[[devices]]
name   =   "pad0"      # spacing kept too
driver = "hid"
stale_after_s = 0.5
backoff_max_s = 0.2
[devices.options]
path = "mock:pad"

# look around
[[bindings]]
target = "head.y"
channel = "pad0/right_x"
deadband = 0.05
calibrate = {{ in_min = -1.0, in_max = 1.0, out_min = -60.0, out_max = 60.0 }}  # turn
smoothing = {{ kind = "one_euro", min_cutoff = 1.0, beta = 0.1 }}

# jaw on the trigger
[[bindings]]
target = "jaw"
channel = "pad0/r2"
clamp = [0.0, 25.0]
"""

WALDO = """# a 5-servo waldo on the demo's left arm
[daemon]
rate_hz = 100

[rig]
file = "{rig}"

[[mocks]]
name = "waldo-bus"
kind = "dynamixel"
[mocks.options]
ids = "1-5"
baud = 1000000
control = "{control}"

[[devices]]
name = "waldo"
driver = "dynamixel"
stale_after_s = 0.25
backoff_max_s = 0.2
[devices.options]
port = "mock:waldo-bus"
baud = 1000000
ids = "1-5"
model = "XM430-W350"
rate_hz = 100
[devices.options.joints.5]
gear_ratio = 2.0         # a 2:1 belt on the elbow

# servo → joint
[[bindings]]
target = "clavicle_l"
channel = "waldo/1/position"
unit = "rad"

[[bindings]]
target = "shoulder_l.x"
channel = "waldo/2/position"
unit = "rad"

[[bindings]]
target = "shoulder_l.y"
channel = "waldo/3/position"
unit = "rad"

[[bindings]]
target = "shoulder_l.z"   # raises the arm
channel = "waldo/4/position"
unit = "rad"

[[bindings]]
target = "elbow_l"
channel = "waldo/5/position"
unit = "rad"
"""


def write_config(tmp: Path, template: str, name: str = "puppet.toml") -> tuple[Path, Path]:
    control = tmp / "hand.json"
    control.write_text("{}")
    path = tmp / name
    path.write_text(template.format(rig=RIG, control=control))
    return path, control


class Hand:
    """Moves a mock by rewriting its control file (atomically, so no half-read)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.state: dict[str, Any] = {}

    def set(self, **values: Any) -> None:
        self.state.update(values)
        tmp = self.path.with_suffix(".tmp")
        tmp.write_text(json.dumps(self.state))
        os.replace(tmp, self.path)


def spawn(*args: str, timeout: float = 30.0) -> pexpect.spawn:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PUPPET_PURE="1", COLUMNS="120")
    return pexpect.spawn(
        sys.executable, ["-m", "puppet", *args], env=env, timeout=timeout,
        encoding="utf-8", cwd=str(ROOT),
    )  # fmt: skip

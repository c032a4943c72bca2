"""``puppet calibrate`` driven through a pty as a person would, the mocks moved by a scripted hand."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pexpect
import pytest
from calib_helpers import PAD, ROOT, WALDO, Hand, spawn, write_config

from puppet.config import load
from puppet.mapping.bindings import Mapping

pytestmark = pytest.mark.slow

STILL = {"shape": "constant", "offset": 0.02, "noise": 0.01}
SWEEP = {"shape": "triangle", "period_s": 1.0, "amplitude": 0.9, "offset": 0.02, "noise": 0.01}


def _capture(c: pexpect.spawn, hand: Hand, name: str, still: object, sweep: object) -> None:
    """One channel: let go, sweep for two periods, let go, try it, keep."""
    c.expect("let go of")
    hand.set(**{name: still})
    c.sendline("")
    c.expect("whole range")
    hand.set(**{name: sweep})
    time.sleep(2.1)
    hand.set(**{name: still})
    c.sendline("")


def test_stick_and_trigger_are_calibrated_and_written_keeping_the_layout(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, PAD)
    before = cfg.read_text()
    hand = Hand(ctl)
    hand.set(right_x=STILL, r2=0.0)
    c = spawn("calibrate", str(cfg), "--device", "pad0")
    _capture(c, hand, "right_x", STILL, SWEEP)
    c.expect("try it")
    hand.set(right_x=0.92)  # full right: the live value shows the mapped +60
    c.expect(r"head\.y\s+\+60\.0")
    hand.set(right_x=STILL)
    c.sendline("")
    c.expect("keep these")
    c.sendline("")
    _capture(
        c, hand, "r2", 0.0, {"shape": "triangle", "period_s": 1.0, "amplitude": 0.5, "offset": 0.5}
    )
    c.expect("try it")
    c.sendline("")
    c.expect("keep these")
    c.sendline("y")
    c.expect(r"write these into .*\[y/N\]")
    c.sendline("y")
    c.expect("written")
    c.expect(pexpect.EOF)
    c.close()
    assert c.exitstatus == 0
    assert "Traceback" not in (c.before or "")
    assert Path(str(cfg) + ".bak").read_text() == before
    after = cfg.read_text()
    for kept in ("(a comment the calibration must keep)", 'name   =   "pad0"      # spacing kept too',
                 "# look around", "# jaw on the trigger", "  # turn", "clamp = [0.0, 25.0]"):  # fmt: skip
        assert kept in after
    config = load(cfg)
    head, jaw = config.bindings
    assert head.calibrate is not None and jaw.calibrate is not None
    assert head.calibrate.in_min == pytest.approx(-0.86, abs=0.04)
    assert head.calibrate.in_max == pytest.approx(0.9, abs=0.04)
    assert head.calibrate.center == pytest.approx(0.02, abs=0.02)
    assert (head.calibrate.out_min, head.calibrate.out_max) == (-60.0, 60.0)  # kept
    assert 0.02 <= head.deadband <= 0.25
    assert head.smoothing.kind == "one_euro" and 0.5 <= head.smoothing.min_cutoff <= 10
    assert jaw.calibrate.center is None  # a trigger: one-sided
    assert (jaw.calibrate.in_min, jaw.calibrate.out_min, jaw.calibrate.out_max) == (
        pytest.approx(0.02, abs=0.02), 0.0, 25.0,
    )  # fmt: skip
    # The puppet then moves as calibrated: full right turns the head 60°, rest stays near 0.
    m = Mapping([replace_smoothing(head)], lambda ch: 0, [0.0], [True])
    for raw, want in ((0.92, 60.0), (0.02, 0.0), (-0.9, -60.0)):
        m.step(np.array([raw]), np.ones(1, dtype=bool), 0.0, 0.01)
        assert m.out[0] == pytest.approx(want, abs=0.5)
    hand.set(right_x=SWEEP, r2=0.3)
    run = subprocess.run(
        [sys.executable, "-m", "puppet", "run", str(cfg), "--headless", "--duration", "1.5", "--json"],
        capture_output=True, text=True, timeout=60, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)
    (pad,) = summary["devices"]
    assert pad["health"] == "ok" and pad["samples"] > 100


def replace_smoothing(b):  # type: ignore[no-untyped-def]
    from dataclasses import replace

    from puppet.config.model import SmoothingConfig

    return replace(b, smoothing=SmoothingConfig())


REST = {"1": 3.0, "2": -5.0, "3": 8.0, "4": 12.0, "5": -60.0}


def test_waldo_zero_and_signs_are_found_and_written(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, WALDO)
    hand = Hand(ctl)
    hand.set(**REST)
    c = spawn("calibrate", str(cfg), "--device", "waldo", "--zero")
    c.expect(r"T pose")
    c.expect("rest pose")
    c.sendline("")
    c.expect("straight up")
    hand.set(**{"4": 12.0 - 90.0})  # servo 4 is mounted reversed
    time.sleep(0.3)
    c.sendline("")
    c.expect("back to the rest")
    hand.set(**REST)
    c.sendline("")
    c.expect("right angle")
    hand.set(**{"5": -60.0 + 2 * 90.0 * 1.5})  # the belt is 3:1, not the configured 2:1
    time.sleep(0.3)
    c.sendline("")
    c.expect("back to the rest")
    hand.set(**REST)
    c.sendline("")
    c.expect("warning: servo 5: measured gear ratio 3")
    c.expect("write these")
    c.sendline("y")
    c.expect(pexpect.EOF)
    c.close()
    assert c.exitstatus == 0
    text = cfg.read_text()
    assert "gear_ratio = 2.0         # a 2:1 belt on the elbow" in text
    assert "# servo → joint" in text
    joints = load(cfg).devices[0].options.joints
    ticks = {i: 2048 + deg / 360 * 4096 for i, deg in REST.items()}
    for i in REST:
        assert joints[i].zero == pytest.approx(ticks[i], abs=2)
    assert joints["4"].direction == -1
    assert joints["5"].direction == 1
    assert joints["5"].gear_ratio == 2.0  # only warned about
    # The waldo now reads 0 in the rest pose and +90° raised.
    from puppet.calibrate.session import Session

    s = Session(load(cfg))
    s.start()
    try:
        assert s.wait_ready("waldo")
        time.sleep(0.3)
        assert s.latest("waldo/4/position") == pytest.approx(0.0, abs=0.01)
        hand.set(**{"4": 12.0 - 90.0})
        time.sleep(0.4)
        assert s.latest("waldo/4/position") == pytest.approx(math.pi / 2, abs=0.01)
    finally:
        s.stop()

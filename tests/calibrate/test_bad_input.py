"""Bad input in ``puppet calibrate``: a clear line, no traceback, the config untouched."""

from __future__ import annotations

import time
from pathlib import Path

import pexpect
import pytest
from calib_helpers import PAD, WALDO, Hand, spawn, write_config

pytestmark = pytest.mark.slow

STILL = {"shape": "constant", "offset": 0.02, "noise": 0.01}


def _finish(c: pexpect.spawn, cfg: Path, before: str) -> str:
    c.expect(pexpect.EOF)
    c.close()
    out = c.before or ""
    assert "Traceback" not in out
    assert cfg.read_text() == before
    assert not Path(str(cfg) + ".bak").exists()
    assert "is unchanged" in out
    return out


def _start(tmp_path: Path) -> tuple[pexpect.spawn, Hand, Path, str]:
    cfg, ctl = write_config(tmp_path, PAD)
    hand = Hand(ctl)
    hand.set(right_x=STILL, r2=0.0)
    return spawn("calibrate", str(cfg)), hand, cfg, cfg.read_text()


def test_unplugged_mid_capture(tmp_path: Path) -> None:
    c, hand, cfg, before = _start(tmp_path)
    c.expect("let go of")
    c.sendline("")
    c.expect("whole range")
    hand.set(unplugged=True)
    c.expect("error: device pad0 went offline")
    _finish(c, cfg, before)
    assert c.exitstatus == 1


def test_a_channel_that_never_moves_can_be_skipped(tmp_path: Path) -> None:
    c, _, cfg, before = _start(tmp_path)
    c.expect("let go of")
    c.sendline("")
    c.expect("whole range")
    time.sleep(0.8)
    c.sendline("")
    c.expect("never moved")
    c.expect(r"\[r\]etry, \[s\]kip")
    c.sendline("s")
    c.expect(r"\[2/2\] pad0/r2")
    c.expect("let go of")
    c.sendline("q")
    out = _finish(c, cfg, before)
    assert "calibration stopped" in out


def test_centre_outside_the_swept_range(tmp_path: Path) -> None:
    c, hand, cfg, before = _start(tmp_path)
    hand.set(right_x=0.6)  # held over to the right while "resting"
    c.expect("let go of")
    c.sendline("")
    c.expect("whole range")
    hand.set(right_x={"shape": "triangle", "period_s": 0.8, "amplitude": 0.5, "offset": -0.4})
    time.sleep(1.2)
    c.sendline("")
    c.expect("outside the swept range")
    c.expect(r"\[r\]etry")
    c.sendline("q")
    _finish(c, cfg, before)


@pytest.mark.parametrize("step", ["prompt", "resting", "sweeping", "keep", "write"])
def test_ctrl_c_at_any_step(tmp_path: Path, step: str) -> None:
    c, hand, cfg, before = _start(tmp_path)
    c.expect("let go of")
    if step != "prompt":
        c.sendline("")
        if step == "resting":
            c.expect("resting")
        else:
            c.expect("whole range")
            hand.set(right_x={"shape": "triangle", "period_s": 0.5, "amplitude": 0.9})
            time.sleep(1.0)
            if step != "sweeping":
                hand.set(right_x=STILL)
                c.sendline("")
                c.expect("try it")
                c.sendline("")
                c.expect("keep these")
                if step == "write":
                    c.sendline("")
                    c.expect(r"let go of")  # the trigger: skip it, then the final question
                    c.sendline("")
                    c.expect("whole range")
                    time.sleep(0.7)  # a sweep lasts at least half a second
                    c.sendline("")
                    c.expect(r"\[s\]kip")
                    c.sendline("s")
                    c.expect(r"write these into")
    c.sendintr()
    out = _finish(c, cfg, before)
    assert "Ctrl-C" in out
    assert c.exitstatus == 130


def test_ctrl_c_while_posing_the_waldo(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, WALDO)
    Hand(ctl).set(**{"1": 0.0})
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg), "--device", "waldo", "--zero")
    c.expect("rest pose")
    c.sendline("")
    c.expect("straight up")
    c.sendintr()
    _finish(c, cfg, before)


def test_waldo_unplugged_before_the_pose(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, WALDO)
    hand = Hand(ctl)
    hand.set(**{"1": 0.0})
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg), "--device", "waldo", "--zero")
    c.expect("rest pose")
    c.sendline("")
    c.expect("straight up")
    hand.set(unplugged=True)
    time.sleep(0.8)
    c.sendline("")
    c.expect("error: device waldo went offline")
    _finish(c, cfg, before)


def test_a_waldo_joint_that_never_moves_can_be_skipped(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, WALDO)
    Hand(ctl).set(**{"4": 10.0})
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg), "--device", "waldo", "--zero")
    c.expect("rest pose")
    c.sendline("")
    c.expect("straight up")
    c.sendline("")  # the hand did not raise the arm
    c.expect(r"servo 4 \(shoulder_l\.z\): the servo turned only 0\.0°")
    c.expect(r"\[s\]kip")
    c.sendline("s")
    c.expect("back to the rest")
    c.sendline("q")
    _finish(c, cfg, before)


def test_a_device_that_is_not_there(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, PAD)
    Hand(ctl).set(unplugged=True)
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg))
    c.expect("device pad0 sends nothing: is it plugged in")
    out = _finish(c, cfg, before)
    assert c.exitstatus == 1, out


def test_a_pose_that_is_not_held_still_is_asked_again(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, WALDO)
    hand = Hand(ctl)
    hand.set(**{"2": {"shape": "sine", "period_s": 1.0, "amplitude": 20.0}})
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg), "--device", "waldo", "--zero")
    c.expect("rest pose")
    c.sendline("")
    c.expect(r"servo 2 moved \d+° while the pose was held: hold it still")
    c.expect("rest pose")
    hand.set(**{"2": 0.0})
    time.sleep(0.2)
    c.sendline("")
    c.expect("straight up")
    c.sendline("q")
    _finish(c, cfg, before)


def test_unknown_device_or_target_is_one_line(tmp_path: Path) -> None:
    cfg, _ = write_config(tmp_path, PAD)
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg), "--device", "pad9")
    c.expect("a device named 'pad9'")
    c.expect(pexpect.EOF)
    c.close()
    assert c.exitstatus == 2 and "Traceback" not in (c.before or "")
    c = spawn("calibrate", str(cfg), "--target", "nose")
    c.expect("no binding reads a single channel for nose")
    _finish(c, cfg, before)
    assert c.exitstatus == 1


def test_target_picks_the_bindings(tmp_path: Path) -> None:
    cfg, ctl = write_config(tmp_path, PAD)
    Hand(ctl).set(r2=0.0)
    before = cfg.read_text()
    c = spawn("calibrate", str(cfg), "--target", "jaw")
    c.expect(r"\[1/1\] pad0/r2 → jaw")
    c.expect("let go of")
    c.sendline("q")
    _finish(c, cfg, before)

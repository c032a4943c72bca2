"""The guided steps: capture each bound channel's range, or zero a Dynamixel waldo.

Each flow returns the edits to write; nothing is written here. The terminal
side is :class:`Terminal` (a line prompt and a live status line).
"""

from __future__ import annotations

import math
import re
import select
import sys
import termios
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any, TextIO

import numpy as np

from puppet import registry
from puppet.calibrate.capture import (
    CaptureError,
    check_centre,
    check_moved,
    rest_stats,
    sweep_stats,
)
from puppet.calibrate.propose import RangeProposal, propose_direction, propose_range, propose_zero
from puppet.calibrate.session import DeviceLost, Session
from puppet.config.model import BindingConfig, CalibrateConfig, Config, SmoothingConfig
from puppet.mapping.bindings import Mapping
from puppet.rig.skeleton import DofKind

REST_S = 1.0
HOLD_S = 0.6
HOLD_STILL_DEG = 3.0  # a held pose may wobble this much
MIN_SWEEP_S = 0.5
MAX_SWEEP_S = 120.0


class Aborted(Exception):
    """The person quit (q, or end of input)."""


class Terminal:
    def __init__(self, inp: TextIO = sys.stdin, out: TextIO = sys.stdout) -> None:
        self.inp, self.out = inp, out

    def say(self, text: str = "") -> None:
        self.out.write(text + "\n")
        self.out.flush()

    def drop_typed_ahead(self) -> None:
        """Forget what was typed before a question (an Enter pressed twice answers nothing)."""
        try:
            if self.inp.isatty():
                termios.tcflush(self.inp.fileno(), termios.TCIFLUSH)
        except (OSError, ValueError, termios.error):
            pass

    def ask(self, prompt: str) -> str:
        self.drop_typed_ahead()
        self.out.write(prompt)
        self.out.flush()
        line = self.inp.readline()
        if not line:
            raise Aborted("end of input")
        answer = line.strip().lower()
        if answer == "q":
            raise Aborted("quit")
        return answer

    def live(
        self,
        render: Callable[[], str],
        *,
        min_s: float = 0.0,
        max_s: float = MAX_SWEEP_S,
        enter: bool = True,
        check: Callable[[], None] = lambda: None,
    ) -> None:
        """Redraw one status line until Enter (after ``min_s``) or ``max_s``."""
        t0 = time.monotonic()
        pressed = False  # an Enter before min_s ends the step once min_s is reached
        while True:
            check()
            self.out.write("\r  " + render() + "\x1b[K")
            self.out.flush()
            elapsed = time.monotonic() - t0
            if elapsed >= max_s or (pressed and elapsed >= min_s):
                break
            ready = select.select([self.inp], [], [], 0.1)[0] if enter and not pressed else []
            if ready:
                line = self.inp.readline()
                if not line:
                    raise Aborted("end of input")
                if line.strip().lower() == "q":
                    raise Aborted("quit")
                pressed = True
            elif not enter or pressed:
                time.sleep(0.05)
        self.out.write("\n")
        self.out.flush()


# -- ranges ------------------------------------------------------------------------------

_HINTS = (
    (r"^left_x$", "the left stick left and right"),
    (r"^left_y$", "the left stick up and down"),
    (r"^right_x$", "the right stick left and right"),
    (r"^right_y$", "the right stick up and down"),
    (r"^[lr][12t]$", "the {} trigger"),
)


def hint(channel: str) -> str:
    """What to move, in words, for a channel's local name."""
    local = channel.split("/", 1)[-1]
    for pattern, words in _HINTS:
        if re.match(pattern, local):
            return words.format(local.upper())
    return channel


def _bar(x: float, lo: float, hi: float, width: int = 30) -> str:
    if not math.isfinite(x) or not hi > lo:
        return "[" + " " * width + "]"
    k = round((min(max(x, lo), hi) - lo) / (hi - lo) * (width - 1))
    return "[" + "-" * k + "|" + "-" * (width - 1 - k) + "]"


def _out_range(b: BindingConfig, config: Config) -> tuple[float, float]:
    """The output range to keep: the binding's, else the target's limits in the binding's unit."""
    if b.calibrate is not None:
        return (b.calibrate.out_min, b.calibrate.out_max)
    if b.clamp is not None:
        return b.clamp
    sk = config.skeleton()
    k = sk.dof_index.get(b.target)
    if k is not None:
        lo, hi = float(sk.lower[k]), float(sk.upper[k])
        if math.isfinite(lo) and math.isfinite(hi):
            if sk.dof_kind[k] == DofKind.ROTATION and b.unit in ("", "deg"):
                lo, hi = math.degrees(lo), math.degrees(hi)
            return (round(lo, 3), round(hi, 3))
    return (-1.0, 1.0)


def _mapped(b: BindingConfig, p: RangeProposal) -> Callable[[float, float], float]:
    """The binding with the proposal applied, as raw value → output (user units)."""
    cal = CalibrateConfig(p.in_min, p.in_max, p.center, p.out_min, p.out_max)
    smoothing = b.smoothing
    if smoothing.kind in ("none", "one_euro"):
        smoothing = SmoothingConfig("one_euro", min_cutoff=p.min_cutoff, beta=p.beta)
    new = replace(b, calibrate=cal, deadband=p.deadband, smoothing=smoothing, rate=None)
    m = Mapping([new], lambda c: 0, [0.0], [False])
    last = [time.monotonic()]
    raw, fresh = np.zeros(1), np.ones(1, dtype=bool)

    def f(x: float, now: float) -> float:
        dt = max(1e-4, now - last[0])
        last[0] = now
        raw[0] = x if math.isfinite(x) else 0.0
        m.step(raw, fresh, now, dt)
        return float(m.out[0])

    return f


@dataclass
class RangeResult:
    index: int
    binding: BindingConfig
    proposal: RangeProposal
    edits: dict[str, Any]


def range_edits(b: BindingConfig, p: RangeProposal) -> dict[str, Any]:
    """The keys of a binding the proposal changes (smoothing only when One Euro or none)."""
    edits: dict[str, Any] = {"calibrate": p.calibrate_table()}
    if p.center is None:
        edits["calibrate"]["center"] = None
    if p.deadband != b.deadband:
        edits["deadband"] = p.deadband
    if b.smoothing.kind in ("none", "one_euro"):
        edits["smoothing"] = p.smoothing_table()
    return edits


def calibrate_ranges(
    config: Config, session: Session, term: Terminal, device: str | None = None
) -> list[RangeResult]:
    """Capture every bound channel (of ``device``) in turn; the accepted proposals."""
    todo = [
        (i, b)
        for i, b in enumerate(config.bindings)
        if b.channel and (device is None or b.channel.split("/", 1)[0] == device)
    ]
    if not todo:
        raise CaptureError(
            "no binding reads a single channel" + (f" of device {device}" if device else "")
        )
    skipped_multi = [b.target for b in config.bindings if not b.channel]
    if skipped_multi:
        term.say(
            f"(bindings that mix several inputs are left as they are: {', '.join(skipped_multi)})"
        )
    seen: dict[str, RangeProposal] = {}
    results: list[RangeResult] = []
    for n, (i, b) in enumerate(todo, 1):
        dev = b.channel.split("/", 1)[0]
        if not session.wait_ready(dev):
            raise DeviceLost(f"device {dev} sends nothing: is it plugged in?")
        term.say(f"\n[{n}/{len(todo)}] {b.channel} → {b.target}")
        if b.channel in seen:
            term.say("  the same channel as before: its capture is used again")
            p = replace(
                seen[b.channel], out_min=_out_range(b, config)[0], out_max=_out_range(b, config)[1]
            )
            results.append(RangeResult(i, b, p, range_edits(b, p)))
            continue
        result = _one_range(config, session, term, i, b, dev)
        if result is not None:
            seen[b.channel] = result.proposal
            results.append(result)
    return results


def _one_range(
    config: Config, session: Session, term: Terminal, i: int, b: BindingConfig, dev: str
) -> RangeResult | None:
    ch = b.channel

    def check() -> None:
        session.check(dev)

    while True:
        term.ask(f"  let go of {hint(ch)} and press Enter ")
        session.begin([ch])
        term.live(
            lambda: f"resting… {session.latest(ch):+.4f}", max_s=REST_S, enter=False, check=check
        )
        rest_rec = session.end()[ch]
        term.drop_typed_ahead()
        term.say(
            f"  now move {hint(ch)} through its whole range a few times, then let go and press Enter"
        )
        session.begin([ch])
        term.live(_sweep_line(session, ch), min_s=MIN_SWEEP_S, check=check)
        sweep_rec = session.end()[ch]
        try:
            rest = rest_stats([v for _, v in rest_rec], REST_S)
            sweep = sweep_stats([v for _, v in sweep_rec], [t for t, _ in sweep_rec])
            if len({round(v, 9) for _, v in sweep_rec + rest_rec}) <= 2 and sweep.span > 0:
                term.say(f"  {ch} is a button (two values): nothing to calibrate, skipped")
                return None
            spec = session.spec(ch)
            check_moved(rest, sweep, None if spec is None else spec.maximum - spec.minimum)
            check_centre(rest, sweep)
            descending = b.calibrate is not None and b.calibrate.in_min > b.calibrate.in_max
            p = propose_range(
                rest, sweep, _out_range(b, config), descending=descending,
                loop_hz=config.daemon.rate_hz,
            )  # fmt: skip
        except CaptureError as exc:
            term.say(f"  {exc}")
            answer = term.ask("  [r]etry, [s]kip this channel or [q]uit? ")
            if answer.startswith("s"):
                return None
            continue
        term.say(
            f"  measured: rest {rest.centre:+.4f} ± {rest.noise:.2g}, range "
            f"[{sweep.minimum:+.4f}, {sweep.maximum:+.4f}]"
        )
        term.say("  proposed: calibrate = " + _inline(p.calibrate_table()))
        term.say(f"            deadband = {p.deadband}")
        if b.smoothing.kind in ("none", "one_euro"):
            term.say("            smoothing = " + _inline(p.smoothing_table()))
        else:
            term.say(f"            smoothing: your {b.smoothing.kind} filter is kept")
        term.drop_typed_ahead()
        term.say(f"  try it: move {hint(ch)}; the value {b.target} would get (Enter when done)")
        term.live(_mapped_line(session, b, p), check=check)
        answer = term.ask("  keep these values? [Y]es, [r]etry, [s]kip, [q]uit ")
        if answer.startswith("r"):
            continue
        if answer.startswith("s"):
            return None
        return RangeResult(i, b, p, range_edits(b, p))


def _sweep_line(session: Session, ch: str) -> Callable[[], str]:
    """The live line while sweeping: the value and the range so far."""
    lo, hi = math.inf, -math.inf

    def show() -> str:
        nonlocal lo, hi
        x = session.latest(ch)
        if math.isfinite(x):
            lo, hi = min(lo, x), max(hi, x)
        return f"{x:+.4f}  min {lo:+.4f}  max {hi:+.4f}"

    return show


def _mapped_line(session: Session, b: BindingConfig, p: RangeProposal) -> Callable[[], str]:
    """The live line while trying a proposal: the target's value and a bar over its range."""
    mapped = _mapped(b, p)
    out_lo, out_hi = sorted((p.out_min, p.out_max))

    def show() -> str:
        y = mapped(session.latest(b.channel), time.monotonic())
        return f"{b.target} {y:+9.3f} {_bar(y, out_lo, out_hi)}"

    return show


def _inline(t: dict[str, Any]) -> str:
    return (
        "{ "
        + ", ".join(f'{k} = "{v}"' if isinstance(v, str) else f"{k} = {v}" for k, v in t.items())
        + " }"
    )


# -- waldo zeroing ----------------------------------------------------------------------------

REST_DIAGRAM = r"""
            O
      ------+------      arms straight out to the sides (T pose),
            |            elbows and wrists straight,
           / \           palms down
          /   \
"""


@dataclass(frozen=True)
class Gesture:
    prompt: str
    dof: str  # the joint it turns
    degrees: float  # how far, in the character's convention (sign from the rig)


def gestures(config: Config, dofs: set[str]) -> list[Gesture]:
    """The poses that find the bound joints' signs: raise each arm, bend each elbow."""
    sk = config.skeleton()
    found = []
    for side, word in (("l", "left"), ("r", "right")):
        shoulder = f"shoulder_{side}.z"
        if shoulder in dofs:
            sign = _raise_sign(config, f"shoulder_{side}")
            found.append(
                Gesture(f"raise the {word} arm to point straight up (90°)", shoulder, 90.0 * sign)
            )
        elbow = f"elbow_{side}"
        if elbow in dofs:
            k = sk.dof_names.index(elbow)
            lo, hi = float(sk.lower[k]), float(sk.upper[k])
            sign = 1.0 if abs(hi) >= abs(lo) or not math.isfinite(lo) else -1.0
            found.append(
                Gesture(f"bend the {word} elbow to a right angle (90°)", elbow, 90.0 * sign)
            )
    return found


def _raise_sign(config: Config, joint: str) -> float:
    """+1 when turning the joint about +z lifts its child (the arm) at rest, else −1."""
    sk = config.skeleton()
    if joint not in sk.names:
        return 1.0
    children = sk.children[list(sk.names).index(joint)]
    if not children:
        return 1.0
    lift = float(sk.offsets[children[0]][0])  # (z × r).y = r.x for a turn about z
    return 1.0 if lift >= 0 else -1.0


@dataclass
class JointResult:
    dxl_id: int
    zero: int
    direction: int | None  # None: no pose moved it
    ratio: float | None
    warning: str


def zero_waldo(config: Config, device: str, term: Terminal) -> tuple[int, list[JointResult]]:
    """Rest pose → zeros; gestures → directions and a gear-ratio check. (device index, joints)."""
    index = next((k for k, d in enumerate(config.devices) if d.name == device), -1)
    if index < 0:
        raise CaptureError(
            f"no device {device!r} (devices: {', '.join(d.name for d in config.devices)})"
        )
    dev = config.devices[index]
    if dev.driver != "dynamixel":
        raise CaptureError(f"--zero is for Dynamixel waldos; {device} uses driver {dev.driver}")
    scale = registry.load("driver", "dynamixel").tick_scale(dev.options.model)
    if scale is None:
        raise CaptureError(f'device {device}: set model = "…" (not auto) to zero it')
    center, tpr = scale
    ids = _ids(dev.options.ids)
    joints_cfg = dev.options.joints
    # read raw: every joint with the default calibration, so value = (ticks − centre)·2π/tpr
    raw_dev = replace(dev, options=replace(dev.options, joints={}))
    raw_cfg = replace(config, devices=tuple(raw_dev if d is dev else d for d in config.devices))
    session = Session(raw_cfg)
    session.start()
    try:
        if not session.wait_ready(device):
            raise DeviceLost(f"device {device} sends nothing: is it plugged in?")
        channels = [f"{device}/{i}/position" for i in ids]

        ref: dict[int, float] = {}  # the rest pose, once captured: angles are shown from it

        def angles() -> str:
            return "  ".join(
                f"{i}:{math.degrees(session.latest(ch) - ref.get(i, 0.0)):+6.1f}°"
                for i, ch in zip(ids, channels)
            )

        def hold(prompt: str) -> dict[int, float]:
            while True:
                try:
                    return hold_once(prompt)
                except CaptureError as exc:
                    term.say(f"  {exc}")

        def hold_once(prompt: str) -> dict[int, float]:
            term.drop_typed_ahead()
            term.say(prompt)
            term.live(angles, check=lambda: session.check(device))
            session.begin(channels)
            term.live(
                lambda: "holding still…",
                max_s=HOLD_S,
                enter=False,
                check=lambda: session.check(device),
            )
            rec = session.end()
            ticks = {}
            for i, ch in zip(ids, channels):
                if not rec[ch]:
                    raise CaptureError(f"servo {i} sent nothing: is it on the bus?")
                moved = math.degrees(max(v for _, v in rec[ch]) - min(v for _, v in rec[ch]))
                if moved > HOLD_STILL_DEG:
                    raise CaptureError(
                        f"servo {i} moved {moved:.0f}° while the pose was held: hold it still"
                    )
                ticks[i] = float(np.median([center + v * tpr / (2 * math.pi) for _, v in rec[ch]]))
            return ticks

        term.say(REST_DIAGRAM)
        rest = hold("  hold the waldo in the character's rest pose shown above and press Enter")
        zeros = {i: propose_zero([t]) for i, t in rest.items()}
        ref.update({i: (t - center) * 2 * math.pi / tpr for i, t in rest.items()})
        term.say("  (servo angles are now shown from the rest pose)")
        by_dof: dict[str, tuple[int, bool]] = {}
        for b in config.bindings:
            for i, ch in zip(ids, channels):
                if b.channel == ch and b.target not in by_dof:
                    by_dof[b.target] = (i, b.invert)
        found: dict[int, tuple[int, float, str]] = {}
        for g in gestures(config, set(by_dof)):
            dxl_id, invert = by_dof[g.dof]
            while True:
                pose = hold(f"  {g.prompt}, hold it there and press Enter")
                servo_delta = (pose[dxl_id] - rest[dxl_id]) * 2 * math.pi / tpr
                joint_delta = math.radians(-g.degrees if invert else g.degrees)
                gear = joints_cfg.get(str(dxl_id))
                ratio = gear.gear_ratio if gear is not None else 1.0
                try:
                    found[dxl_id] = propose_direction(servo_delta, joint_delta, ratio)
                    break
                except CaptureError as exc:
                    term.say(f"  servo {dxl_id} ({g.dof}): {exc}")
                    if term.ask("  [r]etry, [s]kip this pose or [q]uit? ").startswith("s"):
                        break
            term.ask("  back to the rest pose, then press Enter ")
    finally:
        session.stop()
    results = []
    for i in ids:
        d = found.get(i)
        results.append(
            JointResult(i, zeros[i], d[0] if d else None, d[1] if d else None, d[2] if d else "")
        )
    return index, results


def joint_edits(results: list[JointResult]) -> dict[int, dict[str, Any]]:
    out: dict[int, dict[str, Any]] = {}
    for r in results:
        e: dict[str, Any] = {"zero": r.zero}
        if r.direction is not None:
            e["direction"] = r.direction
        out[r.dxl_id] = e
    return out


def _ids(spec: Any) -> list[int]:
    if isinstance(spec, str):
        ids: list[int] = []
        for part in spec.replace(" ", "").split(","):
            if "-" in part:
                a, b = part.split("-", 1)
                ids.extend(range(int(a), int(b) + 1))
            elif part:
                ids.append(int(part))
        return sorted(set(ids))
    return sorted({int(i) for i in spec})

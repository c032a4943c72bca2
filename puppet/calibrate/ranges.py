"""The range flow: each bound channel's rest and sweep → calibrate, deadband, smoothing.

Returns the edits to write; nothing is written here.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from puppet.calibrate.capture import (
    CaptureError,
    check_centre,
    check_moved,
    rest_stats,
    sweep_stats,
)
from puppet.calibrate.propose import RangeProposal, propose_range
from puppet.calibrate.session import DeviceLost, Session
from puppet.calibrate.terminal import Terminal
from puppet.config.model import BindingConfig, CalibrateConfig, Config, SmoothingConfig
from puppet.mapping.bindings import Mapping
from puppet.rig.skeleton import DofKind

REST_S = 1.0
MIN_SWEEP_S = 0.5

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
    config: Config,
    session: Session,
    term: Terminal,
    device: str | None = None,
    targets: list[str] | None = None,
) -> list[RangeResult]:
    """Capture every bound channel (of ``device``, of ``targets``) in turn; the accepted proposals."""
    todo = [
        (i, b)
        for i, b in enumerate(config.bindings)
        if b.channel
        and (device is None or b.channel.split("/", 1)[0] == device)
        and (not targets or b.target in targets)
    ]
    if not todo:
        raise CaptureError(
            "no binding reads a single channel"
            + (f" of device {device}" if device else "")
            + (f" for {', '.join(targets)}" if targets else "")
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

"""Waldo zeroing: the rest pose gives each servo's zero; gestures give its direction.

Reads the servos raw (the device's joint calibration left out) so the ticks
can be recovered; returns the edits to write, nothing is written here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from puppet import registry
from puppet.calibrate.capture import CaptureError
from puppet.calibrate.propose import propose_direction, propose_zero
from puppet.calibrate.session import DeviceLost, Session
from puppet.calibrate.terminal import Terminal
from puppet.config.model import Config

HOLD_S = 0.6
HOLD_STILL_DEG = 3.0  # a held pose may wobble this much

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
    ids = dev.options.id_list()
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

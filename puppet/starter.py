"""``puppet init``: a starter config for what is plugged in.

Detection (:mod:`puppet.discover`) says which devices there are and the
options that match them; a short run of the daemon on those devices alone
says which channels each offers and what they did meanwhile. Every channel
then gets a binding: the moving and centred ones (sticks, servos, pots) onto
a joint of the rig, live; the others (buttons) written out as a commented
block to uncomment. The file is built with tomlkit so the comments are TOML
comments that survive ``puppet calibrate`` rewriting it.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import tomlkit
from tomlkit.items import AoT, Table

from puppet.config.loader import default_config_path, from_dict, load
from puppet.daemon import Daemon
from puppet.discover import MockSpec
from puppet.driver import Found
from puppet.errors import ConfigError
from puppet.rig.skeleton import DofKind
from puppet.types import Sample

CONFIG_NAME = "puppet.toml"
RIG_NAME = "demo-rig.toml"
PROBE_S = 1.2  # long enough for a HID pad's first reports and a waldo's sweep to show
NAMES = {"hid": "pad", "dynamixel": "waldo", "serial": "board", "midi": "midi", "can": "can",
         "osc": "osc", "vmc": "vmc"}  # fmt: skip

# Joints a newcomer expects to move first, in order; each with its share of the joint's range.
PREFERRED = (
    "head.y", "head.x", "chest.z", "jaw", "elbow_l", "shoulder_l.z", "elbow_r", "shoulder_r.z",
    "neck.x", "spine.x", "wrist_l.z", "wrist_r.z", "shoulder_l.x", "shoulder_r.x",
    "knee_l", "knee_r", "hip_l.x", "hip_r.x", "clavicle_l", "clavicle_r",
    # humanoid (VRM/glTF) bone names
    "Head.y", "Head.x", "Chest.z", "Spine.z", "LeftLowerArm", "LeftForeArm", "LeftUpperArm.z",
    "LeftArm.z", "RightLowerArm", "RightForeArm", "RightUpperArm.z", "RightArm.z", "Neck.x",
    "Spine.x", "Spine1.x", "LeftHand.z", "RightHand.z",
)  # fmt: skip
SHARE = 0.7  # of a joint's range: the limits stay out of reach of a full stick throw


@dataclass
class ChannelSeen:
    """A channel's spec and what it did while ``init`` listened."""

    id: str
    unit: str = ""
    minimum: float = -math.inf
    maximum: float = math.inf
    event: bool = False  # no stale time: buttons, notes
    lo: float = math.inf
    hi: float = -math.inf
    samples: int = 0

    @property
    def moved(self) -> bool:
        span = self.hi - self.lo
        scale = (
            self.maximum - self.minimum
            if math.isfinite(self.maximum - self.minimum) and self.maximum > self.minimum
            else max(1.0, abs(self.hi), abs(self.lo))
        )
        return self.samples > 1 and span > 0.02 * scale

    def in_range(self) -> tuple[float, float, str]:
        """The input range of its binding, and where it came from (for the comment)."""
        if (
            math.isfinite(self.minimum)
            and math.isfinite(self.maximum)
            and self.maximum > self.minimum
        ):
            return self.minimum, self.maximum, "the device's own range"
        if self.moved:
            pad = 0.1 * (self.hi - self.lo)
            return self.lo - pad, self.hi + pad, "the range seen during init"
        if self.samples:
            return self.lo - 1.0, self.hi + 1.0, "a guess around the value seen"
        return -1.0, 1.0, "a guess (no data during init)"


@dataclass
class Plan:
    """The devices and bindings a starter config will hold."""

    devices: list[tuple[str, Found]] = field(default_factory=list)
    mocks: list[MockSpec] = field(default_factory=list)
    channels: dict[str, list[ChannelSeen]] = field(default_factory=dict)  # device → channels
    skipped: list[str] = field(default_factory=list)  # devices left out, and why


def name_devices(found: Sequence[Found]) -> list[tuple[str, Found]]:
    """Usable findings with config names: pad0, pad1, waldo, board0 …"""
    usable = [f for f in found if f.ok and f.options and f.family in NAMES]
    counts: dict[str, int] = {}
    out = []
    for f in usable:
        base = NAMES[f.family]
        k = counts.get(base, 0)
        counts[base] = k + 1
        single = base in ("waldo", "osc", "vmc")
        out.append((base if single and k == 0 else f"{base}{k}", f))
    return out


def mocks_for(found: Sequence[tuple[str, Found]], specs: Sequence[MockSpec]) -> list[MockSpec]:
    """The ``[[mocks]]`` a config needs: those its devices name as ``mock:NAME``."""
    wanted = {str(f.details.get("mock", "")) for _, f in found}
    return [s for s in specs if f"mock:{s.name}" in wanted]


# -- the document ---------------------------------------------------------------


def _devices_data(plan: Plan) -> dict[str, Any]:
    data: dict[str, Any] = {
        "mocks": [{"name": m.name, "kind": m.kind, "options": dict(m.options)} for m in plan.mocks],
        "devices": [
            {"name": name, "driver": f.family, "options": dict(f.options)}
            for name, f in plan.devices
        ],
    }
    return data


def listen_channels(
    data: dict[str, Any], source: Path, seconds: float = PROBE_S
) -> dict[str, list[ChannelSeen]]:
    """Run the daemon on just these devices for a moment; each device's channels as seen."""
    cfg = from_dict(data, source)
    daemon = Daemon(cfg)
    seen: dict[str, ChannelSeen] = {}
    lock = threading.Lock()

    def tap(device: str, samples: Sequence[Sample]) -> None:
        with lock:
            for s in samples:
                c = seen.get(s.channel)
                if c is None:
                    c = seen[s.channel] = ChannelSeen(s.channel)
                if math.isfinite(s.value):
                    c.lo, c.hi = min(c.lo, s.value), max(c.hi, s.value)
                    c.samples += 1

    daemon.add_raw_tap(tap)
    daemon.start()
    try:
        time.sleep(seconds)
    finally:
        daemon.stop()
    by_device: dict[str, list[ChannelSeen]] = {d.name: [] for d in cfg.devices}
    for cid in daemon.channels.names():
        spec = daemon.channels.specs.get(cid)
        c = seen.get(cid, ChannelSeen(cid))
        if spec is not None:
            c.unit, c.minimum, c.maximum = spec.unit, spec.minimum, spec.maximum
            c.event = spec.stale_after_s is None
        by_device.setdefault(cid.split("/", 1)[0], []).append(c)
    return by_device


def rig_targets(skeleton: Any) -> list[tuple[str, float, float]]:
    """Binding targets in the order a newcomer wants them, with an output range (degrees)."""
    dofs = list(skeleton.dof_names)
    lower, upper = skeleton.lower, skeleton.upper
    joint_dofs: dict[str, list[int]] = {}
    for i, n in enumerate(dofs):
        joint_dofs.setdefault(n.split(".", 1)[0], []).append(i)
    picked: list[int] = []
    for name in PREFERRED:
        if name in dofs:
            i = dofs.index(name)
        elif name in joint_dofs and len(joint_dofs[name]) == 1:
            i = joint_dofs[name][0]
        else:
            continue
        if i not in picked:
            picked.append(i)
    turns = [i for i in range(len(dofs)) if skeleton.dof_kind[i] != DofKind.TRANSLATION]
    picked = [i for i in picked if i in turns]  # metres are no place for a stick's degrees
    rotational = [i for i in turns if i not in picked]
    out = []
    for i in picked + rotational:
        lo, hi = float(lower[i]), float(upper[i])
        lo_d = math.degrees(lo) if math.isfinite(lo) else -60.0
        hi_d = math.degrees(hi) if math.isfinite(hi) else 60.0
        if lo_d < 0 < hi_d:
            lo_d, hi_d = lo_d * SHARE, hi_d * SHARE
        else:  # a hinge from 0: most of its travel
            lo_d, hi_d = lo_d, lo_d + (hi_d - lo_d) * SHARE
        name = dofs[i]
        single = len(joint_dofs[name.split(".", 1)[0]]) == 1
        out.append((name.split(".", 1)[0] if single else name, round(lo_d, 1), round(hi_d, 1)))
    return out


def _priority(c: ChannelSeen) -> int:
    """0 moved while init listened, 1 an axis (centred or unbounded), 2 a 0..1 value or a
    hat switch, 3 an event channel (a button, a note) that did not move."""
    if c.moved:
        return 0
    if c.event:
        return 3
    if c.id.rsplit("/", 1)[-1].startswith("hat"):
        return 2
    return 1 if c.minimum < 0 < c.maximum or not math.isfinite(c.minimum) else 2


def _binding(c: ChannelSeen, target: str, lo_out: float, hi_out: float) -> Table:
    in_lo, in_hi, where = c.in_range()
    t = tomlkit.table()
    t.add("target", target)
    t.add("channel", c.id)
    cal = tomlkit.inline_table()
    cal.update({"in_min": _num(in_lo), "in_max": _num(in_hi), "out_min": lo_out, "out_max": hi_out})
    t.add("calibrate", cal)
    t["calibrate"].comment(f"input: {where}; `puppet calibrate` measures it")
    if in_lo < 0 < in_hi and abs(in_lo + in_hi) < 1e-9:
        t.add("deadband", 0.05)
    sm = tomlkit.inline_table()
    sm.update({"kind": "one_euro", "min_cutoff": 1.0, "beta": 0.1})
    t.add("smoothing", sm)
    t["smoothing"].comment("jitter vs lag: lower min_cutoff = smoother, higher beta = snappier")
    return t


def _num(v: float) -> float:
    return float(f"{v:.6g}")


def build_document(plan: Plan, rig: dict[str, Any], targets: Sequence[tuple[str, float, float]],
                   record_dir: str = "takes") -> tomlkit.TOMLDocument:  # fmt: skip
    doc = tomlkit.document()
    doc.add(tomlkit.comment("Written by `puppet init` for what was plugged in. Try it:"))
    doc.add(
        tomlkit.comment(
            "  puppet monitor puppet.toml   # every channel live: wiggle one to see its name"
        )
    )
    doc.add(
        tomlkit.comment("  puppet run puppet.toml       # the puppet moves; `r` records a take")
    )
    doc.add(tomlkit.comment("  puppet calibrate puppet.toml # measure each channel's real range"))
    doc.add(tomlkit.nl())
    daemon = tomlkit.table()
    daemon.add("rate_hz", 250)
    key = [c.id for chans in plan.channels.values() for c in chans if not c.event][:3]
    if key:
        daemon.add("key_channels", key)
        daemon["key_channels"].comment("shown raw on the status screen")
    doc.add("daemon", daemon)
    rig_t = tomlkit.table()
    for k, v in rig.items():
        rig_t.add(k, v)
    doc.add("rig", rig_t)
    record = tomlkit.table()
    record.add("dir", record_dir)
    record["dir"].comment("takes land here: `r` in `puppet run`, or --record")
    doc.add("record", record)
    if plan.mocks:
        doc.add(tomlkit.nl())
        doc.add(
            tomlkit.comment("--- mocks: emulated devices (delete this block for the real ones) ---")
        )
        mocks = tomlkit.aot()
        for m in plan.mocks:
            t = tomlkit.table()
            t.comment(m.comment)
            t.add("name", m.name)
            t.add("kind", m.kind)
            t.add("options", _options_table(m.options))
            mocks.append(t)
        doc.add("mocks", mocks)
    doc.add(tomlkit.nl())
    doc.add(
        tomlkit.comment("--- devices: each with the options that find it again after a replug ---")
    )
    devices = tomlkit.aot()
    for name, f in plan.devices:
        t = tomlkit.table()
        t.comment(f"{f.name} ({f.family}) found at {f.address}")
        t.add("name", name)
        t.add("driver", f.family)
        t.add("options", _options_table(f.options))
        devices.append(t)
    doc.add("devices", devices)
    doc.add(tomlkit.nl())
    doc.add(tomlkit.comment("--- bindings: channel → joint (degrees); every channel has one ---"))
    bindings, commented = _bindings(plan, targets)
    if len(bindings):
        doc.add("bindings", bindings)
    if commented:
        doc.add(tomlkit.nl())
        doc.add(
            tomlkit.comment(
                "More channels: uncomment a block and pick its target (`puppet rig show`)."
            )
        )
        for line in commented:
            doc.add(tomlkit.comment(line))
    return doc


def _options_table(options: dict[str, Any]) -> Table:
    t = tomlkit.table()
    for k, v in options.items():
        if isinstance(v, dict):
            inner = tomlkit.table()
            for kk, vv in v.items():
                if isinstance(vv, dict):
                    it = tomlkit.inline_table()
                    it.update(vv)
                    inner.add(kk, it)
                else:
                    inner.add(kk, vv)
            t.add(k, inner)
        elif k in ("vid", "pid") and isinstance(v, int):
            t.add(k, tomlkit.integer(v))  # decimal in TOML; the hex in a comment
            t[k].comment(f"0x{v:04x}")
        else:
            t.add(k, v)
    return t


def _bindings(plan: Plan, targets: Sequence[tuple[str, float, float]]) -> tuple[AoT, list[str]]:
    all_channels = [c for chans in plan.channels.values() for c in chans]
    order = sorted(range(len(all_channels)), key=lambda i: (_priority(all_channels[i]), i))
    live = tomlkit.aot()
    commented: list[str] = []
    free = list(targets)
    spare = list(targets)  # commented blocks suggest the joints left over, then any
    for i in order:
        c = all_channels[i]
        if free and _priority(c) <= 1:
            target, lo, hi = free.pop(0)
            spare = free + [x for x in targets if x not in free]
            t = _binding(c, target, lo, hi)
            what = "moved during init" if c.moved else "a centred axis"
            t.comment(f"{c.id}: {what}")
            live.append(t)
            continue
        target, lo, hi = (
            spare[len(commented) // 6 % len(spare)] if spare else ("head.y", -30.0, 30.0)
        )
        in_lo, in_hi, _ = c.in_range()
        kind = "button" if c.event or (c.minimum == 0 and c.maximum == 1) else "channel"
        commented += [
            "",
            f"[[bindings]]   # {c.id} ({kind})",
            f'target = "{target}"',
            f'channel = "{c.id}"',
            f"calibrate = {{ in_min = {_num(in_lo)}, in_max = {_num(in_hi)}, "
            f"out_min = {lo}, out_max = {hi} }}",
        ]
        if kind == "button":
            commented.append('smoothing = { kind = "slew", max_rate = 180.0 }   # eases a press')
    return live, commented


# -- the command ---------------------------------------------------------------


def rig_for(directory: Path, character: str | None) -> tuple[dict[str, Any], str]:
    """The ``[rig]`` table, and a line saying what it is. Without a character: the demo's
    skeleton copied beside the config (so the folder is self-contained)."""
    if character:
        path = Path(character).resolve()
        if not path.is_file():
            raise ConfigError(
                character, "", "a character file (.vrm, .glb, .gltf, .urdf)", "no such file"
            )
        try:
            rel = str(path.relative_to(directory.resolve()))
        except ValueError:
            rel = str(path)
        return {"file": rel}, f"character {rel}"
    rig_path = directory / RIG_NAME
    if not rig_path.exists():  # kept even with --force: it may hold the user's own joints
        demo = tomlkit.parse(default_config_path().read_text(encoding="utf-8"))
        out = tomlkit.document()
        out.add(
            tomlkit.comment("The demo character's skeleton (joints in degrees, Y up, facing +Z).")
        )
        out.add("rig", demo["rig"])
        rig_path.write_text(tomlkit.dumps(out), encoding="utf-8")
    return {"file": RIG_NAME}, f"the demo rig ({RIG_NAME})"


def _loadable(
    plan: Plan, rig: dict[str, Any], source: Path
) -> tuple[list[tuple[str, Found]], list[str]]:
    """The devices whose options the loader accepts, alone; the others named, with why."""
    keep, skipped = [], []
    for name, f in plan.devices:
        one = Plan(devices=[(name, f)], mocks=mocks_for([(name, f)], plan.mocks))
        try:
            from_dict({**_devices_data(one), "rig": rig}, source)
        except ConfigError as exc:
            skipped.append(f"{name} ({f.name} at {f.address}): {exc}")
            continue
        keep.append((name, f))
    return keep, skipped


def write_starter(directory: Path, found: Sequence[Found], specs: Sequence[MockSpec],
                  character: str | None = None, force: bool = False,
                  probe_s: float = PROBE_S) -> tuple[Path, Plan, str]:  # fmt: skip
    """Write ``directory/puppet.toml``; raises ConfigError (nothing written) when it exists."""
    target = directory / CONFIG_NAME
    if target.exists() and not force:
        raise ConfigError(
            str(target), "", "no existing config (pass --force to overwrite it)", "a file"
        )
    directory.mkdir(parents=True, exist_ok=True)
    plan = Plan(devices=name_devices(found))
    plan.mocks = mocks_for(plan.devices, specs)
    rig, rig_what = rig_for(directory, character)
    probe_source = directory / f".{CONFIG_NAME}.probe"
    plan.devices, plan.skipped = _loadable(plan, rig, probe_source)
    data = _devices_data(plan)
    data["rig"] = rig
    data["daemon"] = {"status": "off", "priority": "normal"}
    if plan.devices:
        plan.channels = listen_channels(data, probe_source, probe_s)
    skeleton = from_dict({"rig": rig}, probe_source).skeleton()
    doc = build_document(plan, rig, rig_targets(skeleton))
    tmp = directory / f".{CONFIG_NAME}.tmp"
    try:
        tmp.write_text(tomlkit.dumps(doc), encoding="utf-8")
        load(tmp)  # never leave a config `puppet check` would refuse
        tmp.replace(target)
    finally:  # refused, Ctrl-C, a full disk: no half-written file left behind
        tmp.unlink(missing_ok=True)
    return target, plan, rig_what

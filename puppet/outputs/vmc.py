"""``[[outputs]] kind = "vmc"``: the pose as a VMC performer stream (VSeeFace, Warudo, EVMC4U…).

What one frame sends, in order, in OSC bundles of at most ``max_datagram`` bytes:

* ``/VMC/Ext/OK 1 3 0 tracking`` (loaded, calibrated, normal mode, tracking
  status: 0 while a device is offline or in fault);
* ``/VMC/Ext/T`` seconds since the stream started;
* ``/VMC/Ext/Root/Pos "root" p q`` (the model root: the world origin, or the
  ``root`` joint; with v2.1's MR scale and offset when configured);
* ``/VMC/Ext/Bone/Pos <HumanBodyBones name> p q`` for every mapped bone,
  ``Hips`` included: local to the nearest sent humanoid parent, rotations
  relative to the humanoid T-pose (the rig at zero, arms along ±X, or the
  ``tpose`` the options give for a rig that rests in another pose), in
  Unity's left-handed frame (:mod:`puppet.humanoid`);
* ``/VMC/Ext/Blend/Val name value`` for each expression, then one
  ``/VMC/Ext/Blend/Apply``.

Sending runs on its own thread on a deadline schedule: at each deadline it
takes the next tick the loop hands over, encodes and sends it, so the rate
does not drift and a datagram leaves right after its tick.
"""

from __future__ import annotations

import socket
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from puppet.clock import Clock
from puppet.config.schema import Where, opt, suggest
from puppet.humanoid import (
    HUMAN_BONES,
    MIRROR_POSITION,
    MIRROR_QUAT,
    resolve_bone_map,
    sent_parent,
)
from puppet.outputs.oscpack import FrameLayout, Template, bundles, quats_from_matrices
from puppet.outputs.schedule import DeadlineSender
from puppet.rig.fk import ForwardKinematics
from puppet.rig.pose import Pose
from puppet.rig.skeleton import DofKind
from puppet.sink import SinkContext, Tick
from puppet.types import Health

VMC_PORT = 39539  # performer → marionette
_MIRROR_ROW = np.concatenate([MIRROR_POSITION, MIRROR_QUAT])  # a (p, q) row into Unity's frame


def parse_endpoint(text: str, default_port: int = VMC_PORT) -> tuple[str, int]:
    """``"host:port"``, ``"[v6]:port"`` or ``"host"`` → (host, port); ValueError when malformed."""
    host, port = text, str(default_port)
    if text.startswith("["):
        end = text.find("]")
        if end < 0:
            raise ValueError("unclosed '['")
        host, rest = text[1:end], text[end + 1 :]
        if rest:
            if not rest.startswith(":"):
                raise ValueError("':port' after ']'")
            port = rest[1:]
    elif text.count(":") == 1:
        host, port = text.split(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError("host:port with a port 1..65535")
    return host, int(port)


@dataclass(frozen=True)
class VmcOptions:
    destinations: tuple[str, ...] = ("127.0.0.1:39539",)
    rate_hz: float = opt(60.0, min=1.0, max=1000.0)
    # humanoid bone (Unity HumanBodyBones name) → rig joint, over the preset's names
    bone_map: dict[str, str] = field(default_factory=dict)
    preset: Literal["puppet", "none"] = "puppet"
    root: str = opt("", doc="rig joint sent as the model root; empty: the world origin")
    root_scale: tuple[float, float, float] | None = None  # v2.1 MR scale (with root_offset)
    root_offset: tuple[float, float, float] | None = None
    send_positions: bool = True  # bone positions; without, only Hips carries one
    vrm: Literal["0", "1"] = "0"  # expression names of the default blend map: A or aa
    # expression → a dof (0..1 over its limits), a binding target or a channel '<device>/<name>'
    blend_map: dict[str, str] = field(default_factory=dict)
    max_datagram: int = opt(1400, min=256, max=65000)
    # the rig's pose that is the humanoid T-pose, dof → degrees (metres for a slide); the
    # dofs not named are 0. Empty: the rig at zero is the T-pose (the demo's, a VRM's).
    tpose: dict[str, float] = field(default_factory=dict)

    def check(self, where: Where) -> None:
        for i, text in enumerate(self.destinations):
            try:
                parse_endpoint(text)
            except ValueError as exc:
                raise where.key("destinations").index(i).error(str(exc), text) from None
        if not self.destinations:
            raise where.key("destinations").error("at least one 'host:port'", "none")
        if (self.root_scale is None) != (self.root_offset is None):
            raise where.key("root_scale").error("root_scale and root_offset together", "one")
        for bone in self.bone_map:
            if bone not in HUMAN_BONES:
                hint = suggest(bone, HUMAN_BONES)
                key = where.key("bone_map").key(bone)
                raise key.error("a Unity HumanBodyBones name (exact case)", bone, hint)


def check_against_rig(options: VmcOptions, config: Any, where: Where) -> None:
    """The bone map, root and blend sources name things this config has."""
    sk = config.skeleton()
    for bone, joint in options.bone_map.items():
        if joint not in sk.index:
            key = where.key("bone_map").key(bone)
            raise key.error("a joint of the rig", joint, suggest(joint, sk.names))
    bones = resolve_bone_map(sk.names, options.bone_map, options.preset)
    if "Hips" not in bones:
        raise where.key("bone_map").error(
            "a joint for 'Hips' (receivers place the avatar by it)", "none"
        )
    for bone, joint in bones.items():
        up = sent_parent(bone, bones)
        if up is not None and bones[up] not in _ancestors(sk, joint):
            key = where.key("bone_map").key(bone)
            raise key.error(f"a joint below {bones[up]!r} (the joint of {up}, its parent)", joint)
    if options.root:
        if options.root not in sk.index:
            raise where.key("root").error(
                "a joint of the rig", options.root, suggest(options.root, sk.names)
            )
        if options.root not in _ancestors(sk, bones["Hips"]):
            raise where.key("root").error(f"an ancestor of {bones['Hips']!r} (Hips)", options.root)
    for dof in options.tpose:
        if dof not in sk.dof_index:
            key = where.key("tpose").key(dof)
            raise key.error("a dof of the rig", dof, suggest(dof, sk.dof_names))
    targets = [b.target for b in config.bindings]
    devices = [d.name for d in config.devices]
    for name, source in options.blend_map.items():
        ok = source in sk.dof_index or source in targets
        ok = ok or ("/" in source and source.split("/", 1)[0] in devices)
        if not ok:
            key = where.key("blend_map").key(name)
            hint = suggest(source, [*sk.dof_names, *targets])
            raise key.error("a dof, a binding target or a channel '<device>/<name>'", source, hint)


def _ancestors(sk: Any, joint: str) -> list[str]:
    out, j = [], int(sk.parents[sk.index[joint]])
    while j >= 0:
        out.append(sk.names[j])
        j = int(sk.parents[j])
    return out


def tpose_q(sk: Any, tpose: dict[str, float]) -> np.ndarray:
    """The dof vector of the T-pose: ``tpose``'s values (degrees → radians, metres as they
    are) on zeros; names the rig lacks are left out (the config check names them)."""
    q = np.zeros(len(sk.dof_names))
    for dof, value in tpose.items():
        d = sk.dof_index.get(dof)
        if d is not None:
            q[d] = value if sk.dof_kind[d] == int(DofKind.TRANSLATION) else np.radians(value)
    return q


class VmcFrame:
    """Encodes one tick as the VMC messages of a frame (no I/O; tested on its own)."""

    def __init__(
        self,
        skeleton: Any,
        options: VmcOptions,
        target_names: Sequence[str] = (),
        channel_names: Callable[[], Sequence[str]] = tuple,
    ) -> None:
        sk = skeleton
        self.options = options
        bones = resolve_bone_map(sk.names, options.bone_map, options.preset)
        self.bones = [b for b in HUMAN_BONES if b in bones]  # enum order: parents first
        slot = {b: i + 1 for i, b in enumerate(self.bones)}  # slot 0: the model root
        self.joints = np.array([sk.index[bones[b]] for b in self.bones], dtype=np.intp)
        self.parent_slot = np.array(
            [slot.get(sent_parent(b, bones) or "", 0) for b in self.bones], dtype=np.intp
        )
        self.hips_slot = slot["Hips"]
        self.root_joint = sk.index[options.root] if options.root else -1
        ref = Pose(sk)  # the humanoid T-pose: the rig at zero, or at ``tpose``
        ref.q[:] = tpose_q(sk, options.tpose)
        ForwardKinematics(sk).compute(ref)
        self.ref_rt = np.swapaxes(ref.world[:, :3, :3], 1, 2).copy()
        self._world_r = np.tile(np.eye(3), (len(self.bones) + 1, 1, 1))
        self._world_p = np.zeros((len(self.bones) + 1, 3))
        self._rotations = np.empty((len(self.bones) + 1, 3, 3))
        self.blends = self._blend_sources(sk, bones, target_names)
        self._channel_names = channel_names
        self._channel_index: dict[str, int] = {}
        n_root = 13 if options.root_scale is not None else 7
        self._ok = {t: Template("/VMC/Ext/OK", [1, 3, 0, t], 0).prefix for t in (0, 1)}
        self._time = Template("/VMC/Ext/T", [], 1)
        self._root = Template("/VMC/Ext/Root/Pos", ["root"], n_root)
        self._bone = [Template("/VMC/Ext/Bone/Pos", [b], 7) for b in self.bones]
        self._blend = [Template("/VMC/Ext/Blend/Val", [name], 1) for name, *_ in self.blends]
        self._apply = Template("/VMC/Ext/Blend/Apply", [], 0).prefix
        self._t0: float | None = None
        layout = [(self._ok[1], 0), (self._time.prefix, 1), (self._root.prefix, n_root)]
        layout += [(t.prefix, 7) for t in self._bone] + [(t.prefix, 1) for t in self._blend]
        self.layout = FrameLayout(
            layout + [(self._apply, 0)] * bool(self._blend), options.max_datagram
        )
        self._values = np.zeros(self.layout.floats)
        self._ref_rt_j = self.ref_rt[self.joints].copy()

    def _blend_sources(
        self, sk: Any, bones: dict[str, str], target_names: Sequence[str]
    ) -> list[tuple[str, str, int, float, float]]:
        """(expression, kind, index, offset, scale): value = clamp((x − offset)·scale, 0, 1)."""
        blend_map = dict(self.options.blend_map)
        jaw = bones.get("Jaw")
        jaw_dofs = sk.dof_slices[sk.index[jaw]] if jaw is not None else slice(0, 0)
        if not blend_map and jaw_dofs.stop > jaw_dofs.start:  # the jaw opens the mouth
            blend_map["A" if self.options.vrm == "0" else "aa"] = sk.dof_names[jaw_dofs.start]
        out: list[tuple[str, str, int, float, float]] = []
        for name, source in blend_map.items():
            if source in sk.dof_index:
                d = sk.dof_index[source]
                lo, hi = float(sk.lower[d]), float(sk.upper[d])
                finite = np.isfinite(lo) and np.isfinite(hi) and hi > lo
                out.append((name, "dof", d, lo if finite else 0.0, 1 / (hi - lo) if finite else 1))
            elif source in target_names:
                out.append((name, "target", list(target_names).index(source), 0.0, 1.0))
            else:
                out.append((name, "channel", -1, 0.0, 1.0))
        self._blend_channels = {name: source for name, source in blend_map.items()}
        return out

    def pose_rows(self, world: np.ndarray) -> np.ndarray:
        """``(1 + bones, 7)``: the root's then each bone's (p, q) in Unity's frame."""
        wr, wp = self._world_r, self._world_p
        j = self.joints
        np.matmul(world[j, :3, :3], self._ref_rt_j, out=wr[1:])
        wp[1:] = world[j, :3, 3]
        if self.root_joint >= 0:
            r = self.root_joint
            wr[0] = world[r, :3, :3] @ self.ref_rt[r]
            wp[0] = world[r, :3, 3]
        parent_rt = np.swapaxes(wr[self.parent_slot], 1, 2)
        rotations = self._rotations  # the root's, then each bone's local one
        rotations[0] = wr[0]
        np.matmul(parent_rt, wr[1:], out=rotations[1:])
        rows = np.empty((len(j) + 1, 7))
        rows[0, :3] = wp[0]
        local_p = rows[1:, :3]
        np.matmul(parent_rt, (wp[1:] - wp[self.parent_slot])[:, :, None], out=local_p[:, :, None])
        if not self.options.send_positions:
            hips = local_p[self.hips_slot - 1].copy()
            local_p[:] = 0.0
            local_p[self.hips_slot - 1] = hips
        rows[:, 3:] = quats_from_matrices(rotations)
        rows *= _MIRROR_ROW
        return rows

    def blend_values(self, tick: Tick) -> list[float]:
        values = []
        for name, kind, index, offset, scale in self.blends:
            if kind == "dof":
                x = float(tick.q[index])
            elif kind == "target":
                x = float(tick.targets[index])
            else:
                x = self._channel(tick, self._blend_channels[name])
            values.append(min(max((x - offset) * scale, 0.0), 1.0))
        return values

    def _channel(self, tick: Tick, channel: str) -> float:
        i = self._channel_index.get(channel)
        if i is None:
            names = self._channel_names()
            if channel not in names:
                return 0.0
            i = self._channel_index[channel] = list(names).index(channel)
        return float(tick.channels[i]) if i < len(tick.channels) else 0.0

    def messages(self, tick: Tick) -> list[bytes]:
        """The frame's OSC messages, in order."""
        if self._t0 is None:
            self._t0 = tick.time
        tracking = 0 if any(d.health in (Health.OFFLINE, Health.FAULT) for d in tick.devices) else 1
        rows = self.pose_rows(tick.world).tolist()
        root = rows[0]
        if self.options.root_scale is not None and self.options.root_offset is not None:
            root = [*root, *self.options.root_scale, *self.options.root_offset]
        out = [self._ok[tracking], self._time.encode([tick.time - self._t0])]
        out.append(self._root.encode(root))
        out += [t.encode(v) for t, v in zip(self._bone, rows[1:])]
        out += [t.encode([v]) for t, v in zip(self._blend, self.blend_values(tick))]
        if self._blend:
            out.append(self._apply)
        return out

    def datagrams(self, tick: Tick) -> list[bytes]:
        """The frame's bundles: :meth:`messages` bundled, written through :attr:`layout`."""
        if self._t0 is None:
            self._t0 = tick.time
        tracking = 0 if any(d.health in (Health.OFFLINE, Health.FAULT) for d in tick.devices) else 1
        self.layout.put(0, self._ok[tracking])
        values, rows = self._values, self.pose_rows(tick.world)
        values[0] = tick.time - self._t0
        n_root = self._root.n
        values[1:8] = rows[0]
        if self.options.root_scale is not None and self.options.root_offset is not None:
            values[8:11], values[11:14] = self.options.root_scale, self.options.root_offset
        bones_end = 1 + n_root + 7 * len(self.bones)
        values[1 + n_root : bones_end] = rows[1:].ravel()
        if self._blend:
            values[bones_end:] = self.blend_values(tick)
        return self.layout.datagrams(values)

    def plain_datagrams(self, tick: Tick) -> list[bytes]:
        """The same bytes message by message (what :meth:`datagrams` is held to)."""
        return bundles(self.messages(tick), self.options.max_datagram)


class VmcOutput(DeadlineSender):
    """The sink: at each deadline the next tick goes out to every destination.

    Inline (:mod:`puppet.outputs.schedule`): the loop's thread encodes and
    sends the frame (non-blocking sockets: a full buffer drops the frame,
    never waits); resolving the destinations and the retries after a fault
    run on the sender's thread.
    """

    Options = VmcOptions
    check_config = staticmethod(check_against_rig)
    inline = True

    def __init__(self, name: str, options: VmcOptions, clock: Clock) -> None:
        super().__init__(name, "vmc", options.rate_hz, clock)
        self.options = options
        self.frame: VmcFrame | None = None
        self.dropped = 0  # frames a full send buffer had no room for
        self._targets: list[tuple[socket.socket, Any, str]] = []

    def start(self, ctx: SinkContext) -> None:
        self.frame = VmcFrame(ctx.skeleton, self.options, ctx.target_names, ctx.channel_names)
        self.start_sending()  # the thread resolves the hosts: a slow DNS never delays the start

    def close(self) -> None:
        self.stop_sending()
        self._disconnect()

    def sending_detail(self) -> str:
        return "sending to " + ", ".join(self.options.destinations)

    def ready(self) -> bool:
        return bool(self._targets)

    def connect(self) -> bool:
        sockets: dict[int, socket.socket] = {}
        targets: list[tuple[socket.socket, Any, str]] = []
        for text in self.options.destinations:
            host, port = parse_endpoint(text)
            try:  # resolved once: sendto with a host name would look it up every datagram
                family, _, _, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
                if family not in sockets:
                    sock = socket.socket(family, socket.SOCK_DGRAM)
                    sock.setblocking(False)  # a full send buffer drops a frame, never waits
                    sockets[family] = sock
            except (OSError, UnicodeError) as exc:
                self.fail(f"cannot resolve {text}: {getattr(exc, 'strerror', None) or exc}")
                for sock in sockets.values():
                    sock.close()
                return False
            targets.append((sockets[family], address, text))
        self._targets = targets  # whole, at once: the loop's thread sends through it
        return True

    def _disconnect(self) -> None:
        targets, self._targets = self._targets, []
        for sock in {id(s): s for s, _, _ in targets}.values():
            sock.close()

    def send(self, tick: Tick) -> bool:
        assert self.frame is not None
        targets = self._targets
        if not targets:  # the thread connects again before the next frame
            return False
        dgrams = self.frame.datagrams(tick)
        for sock, address, text in targets:
            try:
                for d in dgrams:
                    sock.sendto(d, address)
            except BlockingIOError:  # the send buffer is full: this frame is dropped
                self.dropped += 1
                return False
            except OSError as exc:  # no route, refused: fault, resolve again on the retry
                self.fail(f"cannot send to {text}: {exc.strerror or exc}")
                self._disconnect()
                return False
        return True

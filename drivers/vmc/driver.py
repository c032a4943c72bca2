"""``driver = "vmc"``: a VMC performer's stream (a face or hand tracker, another puppet station).

Channels, each converted from Unity's left-handed frame back to the rig's
(:mod:`puppet.humanoid`):

* ``<device>/<Bone>.rx|ry|rz``: the bone's local rotation (relative to the
  T-pose) as Euler angles in radians in the rig's convention, applied in
  ``order`` (``"zxy"``: ``Rz·Rx·Ry``, a ball joint's default), so binding
  ``head.x|y|z`` to ``Head.rx|ry|rz`` reproduces the performer's head;
  ``.qx|qy|qz|qw`` with ``rotation = "quat"`` or ``"both"``;
  ``.px|py|pz`` (metres) with ``positions = true``;
* ``<device>/root.…`` the same for ``/VMC/Ext/Root/Pos``;
* ``<device>/blend/<Name>`` each expression, taken at ``/VMC/Ext/Blend/Apply``;
* ``<device>/ok`` (loaded) and ``<device>/time`` (the sender's clock).

Unknown bone names and messages with the wrong arguments are counted and
ignored (they show in the device's health); addresses VMC does not define
are ignored, as the protocol asks of receivers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from puppet.clock import Clock
from puppet.config.schema import Where, opt
from puppet.driver import Found, Scope
from puppet.drivers.osc.driver import UdpOscDriver
from puppet.drivers.osc.listener import check_listen
from puppet.drivers.osc.wire import Message
from puppet.drivers.vmc.scan import scan
from puppet.humanoid import HUMAN_BONES
from puppet.maths.rot import euler_from_mat
from puppet.types import ChannelSpec, Sample

_BONES = frozenset(HUMAN_BONES)
_ZERO = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class VmcInOptions:
    listen: str = "127.0.0.1:39539"
    allow: tuple[str, ...] = ()
    rotation: Literal["euler", "quat", "both"] = "euler"
    order: str = opt("zxy", doc="Euler order of the .rx|ry|rz channels (the joint's order)")
    positions: bool = False
    stale_after_s: float = opt(0.25, min=0.001)
    queue: int = opt(
        1024, min=1, max=1_000_000, doc="datagrams kept per read; a flood drops the oldest"
    )
    max_datagram: int = opt(65507, min=16, max=65507)
    max_channels: int = opt(1024, min=1, max=4096)

    def check(self, where: Where) -> None:
        check_listen(self.listen, self.allow, where)
        if sorted(self.order) != ["x", "y", "z"]:
            raise where.key("order").error("a permutation of 'xyz'", self.order)


_NUMBERS = frozenset((float, int))  # bool is not int here: type() tells them apart


def _floats(args: tuple[Any, ...], start: int, n: int) -> list[float] | None:
    """``n`` finite numbers from ``args[start:]``, or None."""
    values = args[start : start + n]
    if len(values) < n or not _NUMBERS.issuperset(map(type, values)):
        return None
    return list(map(float, values)) if all(map(math.isfinite, values)) else None


class VmcDriver(UdpOscDriver):
    Options = VmcInOptions
    decode = staticmethod(scan)

    @classmethod
    def discover(cls, scope: Scope) -> list[Found]:
        """VMC performers heard on the default ports (39539 and 39540) within listen_s."""
        from puppet.drivers.osc.probe import listen_all

        return listen_all(scope.vmc_listen, scope.listen_s, "vmc")

    def __init__(self, name: str, options: VmcInOptions, clock: Clock) -> None:
        super().__init__(name, options, clock)
        self._euler: dict[
            str, tuple[float, ...]
        ] = {}  # last angles per bone: continuous unwrapping
        self._pending: dict[str, float] = {}  # Blend/Val until Blend/Apply
        rot = options.rotation
        self._fields = ["r" + a for a in options.order] if rot != "quat" else []
        self._fields += ["qx", "qy", "qz", "qw"] if rot != "euler" else []
        self._fields += ["px", "py", "pz"] if options.positions else []
        self._ids: dict[str, list[str]] = {}  # bone → its channel ids, in field order

    def read(self, timeout: float) -> Sequence[Sample]:
        return self.samples_from(self._messages(timeout))

    def samples_from(self, messages: Sequence[tuple[Message, float]]) -> list[Sample]:
        """Samples from decoded messages (and their arrival times); bad ones counted."""
        poses: dict[str, tuple[list[float], float]] = {}  # the latest per bone: a frame wins
        scalars: dict[str, tuple[float, float]] = {}
        bad = self.counters.bad
        for m, arrived in messages:
            addr, args = m.address, m.args
            if addr == "/VMC/Ext/Bone/Pos" or addr == "/VMC/Ext/Root/Pos":
                values = _floats(args, 1, 7)
                if values is None or not isinstance(args[0], str):
                    bad("ignored", f"{addr}: expected (string, 7 floats), got {len(args)} args")
                    continue
                bone = args[0] if addr.endswith("Bone/Pos") else "root"
                if bone not in _BONES and bone != "root":
                    bad("ignored", f"unknown bone {args[0][:40]!r}")
                    continue
                poses[bone] = (values, arrived)
            elif addr == "/VMC/Ext/Blend/Val":
                weight = _floats(args, 1, 1)
                if weight is None or not isinstance(args[0], str) or not args[0]:
                    bad("ignored", f"{addr}: expected (string, float)")
                    continue
                self._pending[args[0]] = weight[0]
            elif addr == "/VMC/Ext/Blend/Apply":
                for expr, value in self._pending.items():
                    scalars[f"blend/{expr}"] = (value, arrived)
                self._pending.clear()
            elif addr == "/VMC/Ext/OK" and args and isinstance(args[0], int):
                scalars["ok"] = (float(args[0]), arrived)
            elif addr == "/VMC/Ext/T" and _floats(args, 0, 1):
                scalars["time"] = (float(args[0]), arrived)
        samples = self._pose_samples(poses)
        for local, (value, arrived) in scalars.items():
            channel = f"{self.name}/{local}"
            if self._declare(channel, self.options.stale_after_s):
                samples.append(Sample(channel, value, None, arrived))
        if samples:
            self.noise.good(self.clock.now())
        return samples

    def _pose_samples(self, poses: dict[str, tuple[list[float], float]]) -> list[Sample]:
        # Plain floats, one bone at a time: a frame is a few dozen bones, where numpy's
        # per-call cost (worse on a cold cache, between frames) outweighs the arithmetic
        # (``vmc_in_datagram_to_sample_us_p99``).
        out: list[Sample] = []
        euler, quat, positions = (
            self.options.rotation != "quat",
            self.options.rotation != "euler",
            self.options.positions,
        )
        order, stale = self.options.order, self.options.stale_after_s
        zero = False
        for bone, (v, arrived) in poses.items():
            px, py, pz, x, y, z, w = v
            px, y, z = -px, -y, -z  # Unity's frame → the rig's: X mirrored
            norm = math.sqrt(x * x + y * y + z * z + w * w)
            if not norm > 1e-6:
                zero = True
                continue
            x, y, z, w = x / norm, y / norm, z / norm, w / norm
            values: list[float] = []
            if euler:
                r = (
                    1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                    2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                    2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
                )  # fmt: skip
                angles = euler_from_mat(r, order, self._euler.get(bone, _ZERO))
                self._euler[bone] = angles
                values += angles
            if quat:
                values += (x, y, z, w)
            if positions:
                values += (px, py, pz)
            ids = self._ids.get(bone)
            if ids is None:
                ids = [f"{self.name}/{bone}.{f}" for f in self._fields]
                if not all(self._declare(c, stale) for c in ids):
                    continue
                self._ids[bone] = ids
            out += [Sample(c, value, None, arrived) for c, value in zip(ids, values)]
        if zero:
            self.counters.bad("ignored", "a zero quaternion")
        return out

    def channels(self) -> Sequence[ChannelSpec]:
        return tuple(self._specs.values())

"""``[[outputs]] kind = "foxglove"``: the puppet live in Foxglove, through foxglove-sdk.

A WebSocket server (``127.0.0.1:8765`` by default; open it from Foxglove with
"Open connection") publishing, at ``rate_hz`` from its own thread:

* ``/puppet/tf`` — ``foxglove.FrameTransforms``, a frame per joint
  (:mod:`puppet.frames`): the 3D panel draws the skeleton's axes;
* ``/puppet/bones`` — ``foxglove.SceneUpdate``: a line per bone and a sphere
  per joint, so the puppet is visible without a model;

and at ``status_hz`` two JSON topics, each message with the daemon-clock ``t``:

* ``/puppet/channels`` — every channel's latest value and freshness;
* ``/puppet/health`` — each device's health, detail and counters.

Message times are wall-clock nanoseconds (Foxglove's time axis).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from puppet.clock import Clock
from puppet.config.schema import opt
from puppet.frames import RIG, RIG_IN_WORLD, transforms
from puppet.outputs.oscpack import quats_from_matrices
from puppet.outputs.schedule import DeadlineSender
from puppet.outputs.tfpack import TransformsLayout
from puppet.rig.local import local_poses
from puppet.sink import SinkContext, Tick


@dataclass(frozen=True)
class FoxgloveOptions:
    host: str = "127.0.0.1"
    port: int = opt(8765, min=0, max=65535, doc="0: any free port")
    rate_hz: float = opt(60.0, min=1.0, max=1000.0)
    status_hz: float = opt(10.0, min=0.1, max=1000.0, doc="channels and health topics")
    bones: bool = True  # the SceneUpdate of bones


class FoxgloveOutput(DeadlineSender):
    Options = FoxgloveOptions

    def __init__(self, name: str, options: FoxgloveOptions, clock: Clock) -> None:
        super().__init__(name, "foxglove", options.rate_hz, clock)
        self.options = options
        self.server: Any = None
        self._ctx: SinkContext | None = None
        self._wall_offset_ns = 0
        self._next_status = 0.0

    @property
    def port(self) -> int:
        return int(self.server.port) if self.server is not None else 0

    def start(self, ctx: SinkContext) -> None:
        import foxglove
        from foxglove.channels import SceneUpdateChannel
        from foxglove.messages import FrameTransforms

        self._ctx = ctx
        self._context = foxglove.Context()
        sk = ctx.skeleton
        self._frames = TransformsLayout(
            [(p, c) for p, c, _ in transforms(sk.names, sk.parents, np.zeros((len(sk.names), 7)))]
        )
        self._rows = np.zeros((len(sk.names) + 1, 7))
        self._rows[0, 3:] = RIG_IN_WORLD  # rig in world: constant
        self._tf = foxglove.Channel(  # bytes from the layout (tfpack), the SDK's schema
            "/puppet/tf",
            schema=FrameTransforms.get_schema(),
            message_encoding="protobuf",
            context=self._context,
        )
        self._bones = SceneUpdateChannel("/puppet/bones", context=self._context)
        self._channels = foxglove.Channel("/puppet/channels", context=self._context)
        self._health = foxglove.Channel("/puppet/health", context=self._context)
        self._wall_offset_ns = time.time_ns() - round(self.clock.now() * 1e9)
        self._serve()
        self.start_sending()

    def _serve(self) -> bool:
        """Start the WebSocket server; a port in use is a fault, retried by ``send``."""
        import foxglove

        o = self.options
        try:
            self.server = foxglove.start_server(
                name="puppet", host=o.host, port=o.port, context=self._context
            )
        except Exception as exc:  # the SDK raises its own error types for a bind failure
            self.fail(f"cannot serve on {o.host}:{o.port}: {exc}")
            return False
        return True

    def sending_detail(self) -> str:
        return f"serving ws://{self.options.host}:{self.port}"

    def close(self) -> None:
        self.stop_sending()
        if self.server is not None:
            self.server.stop()
            self.server = None

    def send(self, tick: Tick) -> bool:
        from foxglove.messages import Timestamp

        assert self._ctx is not None
        if self.server is None and not self._serve():
            return False
        sk = self._ctx.skeleton
        stamp_ns = round(tick.time * 1e9) + self._wall_offset_ns
        self._rows[1:] = local_poses(tick.world, sk.parents, quats_from_matrices)
        self._tf.log(self._frames.encode(stamp_ns, self._rows), log_time=stamp_ns)
        if self.options.bones:
            stamp = Timestamp(sec=stamp_ns // 1_000_000_000, nsec=stamp_ns % 1_000_000_000)
            self._bones.log(self._scene(tick, stamp), log_time=stamp_ns)
        if tick.time >= self._next_status:
            self._next_status = tick.time + 1.0 / self.options.status_hz
            self._status(tick, stamp_ns)
        return True

    def _scene(self, tick: Tick, stamp: Any) -> Any:
        from foxglove.messages import (
            Color,
            LinePrimitive,
            LinePrimitiveLineType,
            Point3,
            Pose,
            Quaternion,
            SceneEntity,
            SceneUpdate,
            SpherePrimitive,
            Vector3,
        )

        assert self._ctx is not None
        parents = self._ctx.skeleton.parents
        p = tick.world[:, :3, 3]
        child = np.flatnonzero(parents >= 0)
        ends = np.empty((2 * len(child), 3))
        ends[0::2], ends[1::2] = p[parents[child]], p[child]
        identity = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        bone = LinePrimitive(
            type=LinePrimitiveLineType.LineList,
            thickness=0.02,
            points=[Point3(x=x, y=y, z=z) for x, y, z in ends.tolist()],
            color=Color(r=0.9, g=0.75, b=0.3, a=1.0),
        )
        size = Vector3(x=0.04, y=0.04, z=0.04)
        joints = [
            SpherePrimitive(
                pose=Pose(position=Vector3(x=x, y=y, z=z), orientation=identity),
                size=size,
                color=Color(r=0.3, g=0.6, b=0.9, a=1.0),
            )
            for x, y, z in p.tolist()
        ]
        return SceneUpdate(
            entities=[
                SceneEntity(timestamp=stamp, frame_id=RIG, id="bones", lines=[bone], spheres=joints)
            ]
        )

    def _status(self, tick: Tick, stamp_ns: int) -> None:
        assert self._ctx is not None
        names = self._ctx.channel_names()[: len(tick.channels)]
        values = tick.channels[: len(names)].tolist()
        fresh = tick.fresh[: len(names)].tolist()
        self._channels.log(
            {
                "t": tick.time,
                "channels": {n: v for n, v in zip(names, values) if np.isfinite(v)},
                "stale": [n for n, f in zip(names, fresh) if not f],
            },
            log_time=stamp_ns,
        )
        self._health.log(
            {
                "t": tick.time,
                "devices": [d.as_dict() for d in tick.devices],
            },
            log_time=stamp_ns,
        )

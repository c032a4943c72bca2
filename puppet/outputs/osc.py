"""Stream the pose over OSC: plain ``/puppet/…`` messages or the VMC protocol.

VMC (Virtual Motion Capture) is what VTuber tools and game-engine plug-ins read:
``/VMC/Ext/Bone/Pos name px py pz qx qy qz qw`` per bone in its parent's frame,
plus ``/VMC/Ext/Root/Pos``, ``/VMC/Ext/T`` and ``/VMC/Ext/OK``; the performer →
marionette port is 39539. The ``puppet`` protocol sends every degree of freedom
and every joint's world transform. Sending runs on its own thread at
``rate_hz`` from a mailbox, so the loop never waits on the network.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from puppet.clock import Clock
from puppet.config.schema import opt
from puppet.sink import Mailbox, SinkContext, Tick
from puppet.threads import name_this_thread


@dataclass(frozen=True)
class OscOptions:
    host: str = "127.0.0.1"
    port: int = opt(39539, min=1, max=65535)
    protocol: Literal["vmc", "puppet"] = "vmc"
    rate_hz: float = opt(60.0, min=1.0, max=1000.0)
    # rig joint → name sent (e.g. Unity Humanoid bone names for a VMC receiver)
    bone_names: dict[str, str] = field(default_factory=dict)


def quat_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """A rotation matrix → unit quaternion (x, y, z, w), w ≥ 0 (Shepperd's method)."""
    m = r
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = 2.0 * np.sqrt(trace + 1.0)
        w, x, y, z = (
            0.25 * s,
            (m[2, 1] - m[1, 2]) / s,
            (m[0, 2] - m[2, 0]) / s,
            (m[1, 0] - m[0, 1]) / s,
        )
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x, y, z = (
            (m[2, 1] - m[1, 2]) / s,
            0.25 * s,
            (m[0, 1] + m[1, 0]) / s,
            (m[0, 2] + m[2, 0]) / s,
        )
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x, y, z = (
            (m[0, 2] - m[2, 0]) / s,
            (m[0, 1] + m[1, 0]) / s,
            0.25 * s,
            (m[1, 2] + m[2, 1]) / s,
        )
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x, y, z = (
            (m[1, 0] - m[0, 1]) / s,
            (m[0, 2] + m[2, 0]) / s,
            (m[1, 2] + m[2, 1]) / s,
            0.25 * s,
        )
    sign = 1.0 if w >= 0 else -1.0
    return (float(sign * x), float(sign * y), float(sign * z), float(sign * w))


class OscOutput:
    """``[[outputs]] kind = "osc"``: the latest pose, sent at a fixed rate."""

    Options = OscOptions

    def __init__(self, name: str, options: OscOptions, clock: Clock) -> None:
        self.name = name
        self.options = options
        self.clock = clock
        self.sent = 0
        self.errors = 0
        self._mailbox = Mailbox()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"osc:{name}", daemon=True)
        self._client: Any = None
        self._skeleton: Any = None

    def start(self, ctx: SinkContext) -> None:
        from pythonosc.udp_client import SimpleUDPClient

        self._skeleton = ctx.skeleton
        self._client = SimpleUDPClient(self.options.host, self.options.port)
        self._thread.start()

    def consume(self, tick: Tick) -> None:
        self._mailbox.put(tick)

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(2.0)

    def _run(self) -> None:
        name_this_thread()
        period = 1.0 / self.options.rate_hz
        seen = -1
        while not self._stop.wait(period):
            if self._mailbox.version == seen:
                continue
            seen = self._mailbox.version
            tick = self._mailbox.get()
            if tick is None:
                continue
            try:
                for address, args in self.messages(tick):
                    self._client.send_message(address, args)
                self.sent += 1
            except OSError:  # no listener, network down: count and keep going
                self.errors += 1

    def messages(self, tick: Tick) -> list[tuple[str, list[Any]]]:
        """The OSC messages for one tick (pure: tested without a network)."""
        sk = self._skeleton
        out: list[tuple[str, list[Any]]] = []
        if self.options.protocol == "puppet":
            out.append(("/puppet/time", [float(tick.time)]))
            for name, value in zip(sk.dof_names, tick.q):
                out.append((f"/puppet/dof/{name}", [float(value)]))
            for j, name in enumerate(sk.names):
                w = tick.world[j]
                out.append(
                    (f"/puppet/joint/{name}", [*map(float, w[:3, 3]), *quat_from_matrix(w[:3, :3])])
                )
            return out
        rename = self.options.bone_names
        out.append(("/VMC/Ext/OK", [1]))
        out.append(("/VMC/Ext/T", [float(tick.time)]))
        for j, name in enumerate(sk.names):
            parent = int(sk.parents[j])
            world = tick.world[j]
            local = world if parent < 0 else np.linalg.solve(tick.world[parent], world)
            pose = [*map(float, local[:3, 3]), *quat_from_matrix(local[:3, :3])]
            address = "/VMC/Ext/Root/Pos" if parent < 0 else "/VMC/Ext/Bone/Pos"
            out.append((address, [rename.get(name, name), *pose]))
        return out

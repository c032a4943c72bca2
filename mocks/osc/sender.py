"""A UDP sender standing in for a control surface (OSC) or a VMC performer (a tracker).

It sends to a host:port at ``rate_hz`` from its own thread: ``kind = "osc"``
a fader sweep (``/fader/1``, ``/xy`` with two arguments), ``kind = "vmc"`` a
performer's frame (OK, T, root, a few bones with the head turning, a blend
and Apply), built with python-osc. Faults: ``garbage`` sends undecodable
datagrams instead, ``silent`` sends nothing.
"""

from __future__ import annotations

import math
import socket
import threading
import time
from dataclasses import dataclass
from typing import Literal

from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
from pythonosc.osc_message_builder import OscMessageBuilder

from puppet.config.schema import opt

VMC_BONES = ("Hips", "Spine", "Chest", "Neck", "Head")


def _message(address: str, *args: str | float) -> OscMessageBuilder:
    m = OscMessageBuilder(address)
    for a in args:
        m.add_arg(a)
    return m


def osc_datagrams(t: float) -> list[bytes]:
    v = 0.5 + 0.5 * math.sin(2 * math.pi * t / 3.0)
    return [_message("/fader/1", v).build().dgram, _message("/xy", v, 1.0 - v).build().dgram]


def vmc_datagrams(t: float) -> list[bytes]:
    half = math.radians(30) * math.sin(2 * math.pi * t / 4.0) / 2
    bundle = OscBundleBuilder(IMMEDIATELY)
    for m in (
        _message("/VMC/Ext/OK", 1),
        _message("/VMC/Ext/T", t),
        _message("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        *(
            _message(
                "/VMC/Ext/Bone/Pos",
                b,
                0.0,
                0.1,
                0.0,
                0.0,
                -math.sin(half) if b == "Head" else 0.0,
                0.0,
                math.cos(half) if b == "Head" else 1.0,
            )
            for b in VMC_BONES
        ),
        _message("/VMC/Ext/Blend/Val", "A", 0.5 + 0.5 * math.sin(t)),
        _message("/VMC/Ext/Blend/Apply"),
    ):
        bundle.add_content(m.build())
    return [bundle.build().dgram]


class UdpSenderMock:
    def __init__(
        self, host: str, port: int, kind: Literal["osc", "vmc"] = "osc", rate_hz: float = 100.0
    ) -> None:
        self.address = (host, port)
        self.make = osc_datagrams if kind == "osc" else vmc_datagrams
        self.rate_hz = rate_hz
        self.garbage = False
        self.silent = False
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"mock-{kind}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(2.0)

    def _run(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        t0 = time.perf_counter()
        period = 1.0 / self.rate_hz
        try:
            while not self._stop.wait(period):
                if self.silent:
                    continue
                t = time.perf_counter() - t0
                dgrams = [b"\x00junk\xff" * 3] if self.garbage else self.make(t)
                for d in dgrams:
                    sock.sendto(d, self.address)
                self.sent += 1
        finally:
            sock.close()


@dataclass(frozen=True)
class UdpSenderOptions:
    kind: Literal["osc", "vmc"] = "osc"
    host: str = "127.0.0.1"
    port: int = opt(0, min=0, max=65535, doc="0: a free port on the host")
    rate_hz: float = opt(60.0, min=0.1, max=10000.0)


class UdpSenderServer:
    """``[[mocks]] kind = "udp_sender"``: a sender the daemon starts; its endpoint is ``host:port``."""

    Options = UdpSenderOptions

    def __init__(self, name: str, options: UdpSenderOptions | None = None) -> None:
        self.name = name
        self.options = options or UdpSenderOptions()
        self.sender: UdpSenderMock | None = None

    def start(self) -> str:
        o = self.options
        port = o.port
        if not port:
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
                s.bind((o.host, 0))
                port = int(s.getsockname()[1])
        self.sender = UdpSenderMock(o.host, port, o.kind, o.rate_hz)
        self.sender.start()
        return f"{o.host}:{port}"

    def stop(self) -> None:
        if self.sender is not None:
            self.sender.stop()
            self.sender = None

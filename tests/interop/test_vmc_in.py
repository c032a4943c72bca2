"""VMC in: puppet → VMC → puppet reproduces the pose; bad traffic is counted, never raised."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from pythonosc.osc_message_builder import OscMessageBuilder
from vmc_helpers import demo_frame

from puppet.channels import ChannelTable
from puppet.clock import MONOTONIC
from puppet.config import load
from puppet.drivers.vmc.driver import VmcDriver, VmcInOptions
from puppet.humanoid import resolve_bone_map
from puppet.pipeline import Pipeline
from puppet.types import Health, Sample
from tests.configs import write


def osc(address: str, *args: object) -> bytes:
    b = OscMessageBuilder(address)
    for a in args:
        b.add_arg(a)
    return b.build().dgram


class Link:
    """A VMC driver on a free loopback port and a socket that sends to it."""

    def __init__(self, **options: object) -> None:
        self.driver = VmcDriver("vmc", VmcInOptions(listen="127.0.0.1:0", **options), MONOTONIC)
        self.driver.open()
        self.port = self.driver.listener.address[1]
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, *dgrams: bytes) -> None:
        for d in dgrams:
            self.sock.sendto(d, ("127.0.0.1", self.port))

    def read_all(self, want: int = 1, timeout: float = 3.0) -> dict[str, float]:
        got: dict[str, float] = {}
        end = time.monotonic() + timeout
        while time.monotonic() < end and len(got) < want:
            for s in self.driver.read(0.05):
                got[s.channel] = s.value
        return got

    def close(self) -> None:
        self.driver.close()
        self.sock.close()


def _receiver_bindings() -> str:
    """Bindings for a second demo puppet: every dof from the channel VMC gives it back."""
    sk = Pipeline(load()).skeleton
    bones = {j: b for b, j in resolve_bone_map(sk.names, {}, "puppet").items()}
    lines = []
    for spec in sk.joints:
        bone = bones[spec.name]
        for dof, _, axis in spec.dofs():
            if spec.kind.value == "ball":
                coord, sign = dof.split(".")[1], 1.0
            else:  # a hinge about ±x / ±y / ±z
                k = int(np.argmax(np.abs(axis)))
                coord, sign = "xyz"[k], float(np.sign(axis[k]))
            invert = "true" if sign < 0 else "false"
            lines.append(
                f'[[bindings]]\ntarget = "{dof}"\nchannel = "vmc/{bone}.r{coord}"\n'
                f'unit = "rad"\ninvert = {invert}\n'
            )
    return "\n".join(lines)


def _receiver(tmp_path: Path) -> Pipeline:
    demo = Path(__file__).parents[2] / "configs" / "demo.toml"
    text = demo.read_text()
    rig = text[text.index("[rig]") : text.index("# --- devices")]
    config = (
        rig
        + '[[devices]]\nname = "vmc"\ndriver = "vmc"\n[devices.options]\nlisten = "127.0.0.1:0"\n'
        + _receiver_bindings()
    )
    return Pipeline(load(write(tmp_path, config)), ChannelTable())


@settings(max_examples=10)
@given(st.data())
def test_a_pose_survives_puppet_to_vmc_to_puppet(tmp_path_factory, data: st.DataObject) -> None:
    tmp_path = tmp_path_factory.mktemp("rt")
    sender, frame = demo_frame()
    sk = sender.skeleton
    lo = np.maximum(sk.lower, np.radians(-80))
    hi = np.minimum(sk.upper, np.radians(80))
    u = np.array(data.draw(st.lists(st.floats(0, 1), min_size=sk.n_dofs, max_size=sk.n_dofs)))
    sender.pose.q[:] = lo + u * (hi - lo)
    sender.fk.compute(sender.pose)
    link = Link()
    try:
        link.send(*frame.datagrams(sender.tick))
        got = link.read_all(want=3 * len(frame.bones))
    finally:
        link.close()
    receiver = _receiver(tmp_path)
    now = time.perf_counter()
    receiver.channels.update_many(Sample(c, v, None, now) for c, v in got.items())
    receiver.step(now)
    err = np.abs(receiver.pose.q - sender.pose.q)
    assert err.max() <= 1e-5, (sk.dof_names[int(np.argmax(err))], err.max())


def test_blends_arrive_at_apply_and_positions_on_request() -> None:
    link = Link(positions=True, rotation="both")
    try:
        link.send(osc("/VMC/Ext/Blend/Val", "A", 0.25), osc("/VMC/Ext/Blend/Val", "Blink", 1.0))
        assert link.read_all(timeout=0.3) == {}  # nothing until Apply
        link.send(osc("/VMC/Ext/Blend/Apply"))
        link.send(osc("/VMC/Ext/Bone/Pos", "Head", 0.1, 0.2, 0.3, 0.0, 0.0, 0.0, 1.0))
        got = link.read_all(want=12)
    finally:
        link.close()
    assert got["vmc/blend/A"] == 0.25 and got["vmc/blend/Blink"] == 1.0
    assert np.allclose([got["vmc/Head.px"], got["vmc/Head.py"], got["vmc/Head.pz"]],
                       [-0.1, 0.2, 0.3], atol=1e-6)  # fmt: skip
    assert got["vmc/Head.qw"] == 1.0 and got["vmc/Head.rx"] == 0.0


def test_bad_traffic_is_counted_ignored_and_shown() -> None:
    link = Link()
    try:
        link.send(
            b"\x00garbage",
            b"#bundle\x00" + b"\x00" * 8 + b"\x7f\xff\xff\xf0",  # an element past the end
            osc("/VMC/Ext/Bone/Pos", "Head", 1.0),  # too few arguments
            osc("/VMC/Ext/Bone/Pos", "head", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),  # wrong case
            osc("/VMC/Ext/Bone/Pos", "Neck", 0.0, 0.0, 0.0, 0.0, 0.0, float("nan"), 1.0),
            b"/VMC/Ext/T\x00\x00,q\x00\x00\x00\x00\x00\x00",  # an unknown type tag
            osc("/VMC/Ext/Bone/Pos", "Head", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0),
        )
        got = link.read_all(want=3)
        c = link.driver.counters
        assert set(got) == {"vmc/Head.rx", "vmc/Head.ry", "vmc/Head.rz"}
        assert c.malformed == 3 and c.ignored == 3
        health, detail = link.driver.health() or (None, "")
        assert health is Health.OK and "3 malformed" in detail and "3 ignored" in detail
    finally:
        link.close()


def test_a_flood_drops_the_oldest_and_keeps_the_newest() -> None:
    link = Link(queue=16)
    try:
        for i in range(100):  # a burst the socket holds, more than the queue
            link.send(osc("/VMC/Ext/Blend/Val", "A", float(i)), osc("/VMC/Ext/Blend/Apply"))
        time.sleep(0.1)
        got: dict[str, float] = {}
        reads = 0
        while True:  # each read takes a short turn of the backlog
            samples = link.driver.read(0.05)
            reads += 1
            if not samples and not link.driver.listener.pending:
                break
            got.update((s.channel, s.value) for s in samples)
        assert got["vmc/blend/A"] == 99.0  # the newest wins
        assert link.driver.counters.received == 200
        assert link.driver.counters.dropped >= 200 - 16 * reads  # the oldest went
        assert link.driver.counters.dropped > 0
        assert "dropped (flood)" in (link.driver.health() or (None, ""))[1]
    finally:
        link.close()

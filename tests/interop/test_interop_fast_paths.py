"""Each fast path of the live streams held to the plain path it replaces, byte for byte."""

from __future__ import annotations

import dataclasses
import struct

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from vmc_helpers import demo_frame, pose

from puppet.anim import quat
from puppet.outputs.oscpack import FrameLayout, bundles, quats_from_matrices
from puppet.types import DeviceStatus, Health

_DOFS = ("pelvis.x", "pelvis.y", "chest.z", "neck.x", "head.y", "shoulder_l.z", "elbow_l",
         "wrist_r.z", "hip_l.x", "knee_r", "jaw")  # fmt: skip


def _rotations(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return quat.to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))


@settings(max_examples=60)
@given(st.integers(0, 2**32 - 1), st.integers(1, 64))
def test_batched_quaternions_match_from_matrix(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    r = _rotations(rng, n)
    # half turns and the identity: the branches where w is not the largest
    r[: min(n, 4)] = [
        np.eye(3),
        np.diag([1.0, -1, -1]),
        np.diag([-1.0, 1, -1]),
        np.diag([-1.0, -1, 1]),
    ][: min(n, 4)]
    want = quat.to_xyzw(quat.from_matrix(r))
    got = quats_from_matrices(r)
    assert np.allclose(got, want, atol=1e-12)
    assert np.all(got[:, 3] >= 0)


@settings(max_examples=40)
@given(
    st.lists(st.tuples(st.integers(4, 40), st.integers(0, 16)), min_size=1, max_size=40),
    st.integers(64, 2000),
    st.integers(0, 2**32 - 1),
)
def test_a_frame_layout_writes_the_bytes_bundles_would(
    shapes: list[tuple[int, int]], max_bytes: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    prefixes = [bytes(rng.integers(0, 256, 4 * words, dtype=np.uint8)) for words, _ in shapes]
    messages = [(p, n) for p, (_, n) in zip(prefixes, shapes)]
    layout = FrameLayout(messages, max_bytes)
    values = rng.normal(size=layout.floats) * 10.0 ** rng.integers(-3, 4)
    plain, k = [], 0
    for p, n in messages:
        plain.append(p + np.asarray(values[k : k + n], dtype=">f4").tobytes())
        k += n
    assert layout.datagrams(values) == bundles(plain, max_bytes)


@settings(max_examples=30, deadline=None)
@given(
    st.lists(st.floats(-170, 170), min_size=len(_DOFS), max_size=len(_DOFS)),
    st.sampled_from([256, 400, 1400, 65000]),
    st.booleans(),
    st.booleans(),
    st.booleans(),
    st.sampled_from(["0", "1"]),
)
def test_vmc_frames_are_the_plain_messages_bundled(
    angles: list[float], max_datagram: int, positions: bool, mr: bool, offline: bool, vrm: str
) -> None:
    extra = {"root_scale": (1.0, 2.0, 0.5), "root_offset": (0.1, -0.2, 3.0)} if mr else {}
    pipe, frame = demo_frame(
        max_datagram=max_datagram,
        send_positions=positions,
        vrm=vrm,
        root="pelvis" if mr else "",
        **extra,
    )
    pose(pipe, dict(zip(_DOFS, angles)))
    tick = pipe.tick
    if offline:
        status = DeviceStatus("pad", "hid", Health.OFFLINE, 0.0, "", 0, 0, 0, 0.0)
        tick = dataclasses.replace(tick, devices=(status,), time=tick.time + 0.25)
    assert frame.datagrams(tick) == frame.plain_datagrams(tick)


def _frame_bytes(angles: list[float]) -> list[bytes]:
    pipe, frame = demo_frame(blend_map={"Blink": "jaw", "A": "jaw"}, max_datagram=600)
    pose(pipe, dict(zip(_DOFS, angles)))
    return frame.datagrams(pipe.tick)


def _decoded(data: bytes) -> str:
    from puppet.drivers.osc.wire import OscDecodeError, decode

    try:
        return repr(decode(data))  # repr: a NaN read from damaged bytes equals itself
    except OscDecodeError as exc:
        return f"error: {exc}"


def _scanned(data: bytes) -> str:
    from puppet.drivers.osc.wire import OscDecodeError
    from puppet.drivers.vmc.scan import scan

    try:
        return repr(scan(data))
    except OscDecodeError as exc:
        return f"error: {exc}"


@st.composite
def _vmc_traffic(draw: st.DrawFn) -> bytes:
    angles = draw(st.lists(st.floats(-90, 90), min_size=len(_DOFS), max_size=len(_DOFS)))
    dgrams = _frame_bytes(angles)
    data = bytearray(dgrams[draw(st.integers(0, len(dgrams) - 1))])
    for _ in range(draw(st.integers(0, 3))):  # damage: a byte, a cut, an insertion
        op, at = draw(st.integers(0, 2)), draw(st.integers(0, len(data)))
        if op == 0 and at < len(data):
            data[at] = draw(st.integers(0, 255))
        elif op == 1:
            del data[at:]
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=8))
    return bytes(data)


@settings(max_examples=300, deadline=None)
@given(_vmc_traffic())
def test_the_vmc_scan_reads_what_decode_reads(data: bytes) -> None:
    assert _scanned(data) == _decoded(data)


@settings(max_examples=200)
@given(st.binary(max_size=120).map(lambda b: b"#bundle\x00" + b"\x00" * 7 + b"\x01" + b))
def test_the_vmc_scan_agrees_on_any_immediate_bundle(data: bytes) -> None:
    assert _scanned(data) == _decoded(data)


def _sdk_transforms(frames: list[tuple[str, str]], stamp_ns: int, rows: np.ndarray) -> bytes:
    from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Timestamp, Vector3

    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return FrameTransforms(
        transforms=[
            FrameTransform(
                timestamp=Timestamp(sec=sec, nsec=nsec),
                parent_frame_id=p,
                child_frame_id=c,
                translation=Vector3(x=r[0], y=r[1], z=r[2]),
                rotation=Quaternion(x=r[3], y=r[4], z=r[5], w=r[6]),
            )
            for (p, c), r in zip(frames, rows.tolist())
        ]
    ).encode()


def _fields(data: bytes) -> list[tuple[int, object]]:
    """A protobuf message's (field number, value): varints, doubles, bytes (for the test)."""
    out: list[tuple[int, object]] = []
    at = 0
    while at < len(data):
        key, at = _read_varint(data, at)
        kind = key & 7
        if kind == 0:
            value, at = _read_varint(data, at)
            out.append((key >> 3, value))
        elif kind == 1:
            out.append((key >> 3, struct.unpack_from("<d", data, at)[0]))
            at += 8
        else:
            assert kind == 2
            size, at = _read_varint(data, at)
            out.append((key >> 3, data[at : at + size]))
            at += size
    return out


def _read_varint(data: bytes, at: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        byte = data[at]
        at += 1
        value |= (byte & 0x7F) << shift
        shift += 7
        if not byte & 0x80:
            return value, at


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 12),
    st.integers(0, (2**32 - 1) * 10**9),  # the SDK's seconds are 32 bits
    st.integers(0, 2**32 - 1),
    st.booleans(),
)
def test_frame_transforms_are_the_sdks_bytes(n: int, stamp_ns: int, seed: int, zeros: bool) -> None:
    from puppet.outputs.tfpack import TransformsLayout

    rng = np.random.default_rng(seed)
    frames = [("world", "rig")] + [(f"j{k}", f"joint_{k}é") for k in range(n - 1)]
    rows = rng.normal(size=(n, 7)) * 10.0 ** rng.integers(-4, 4)
    if zeros:
        rows[rng.random(size=rows.shape) < 0.3] = 0.0
    layout = TransformsLayout(frames)
    layout.encode(stamp_ns + 1, rng.normal(size=(n, 7)))  # an earlier frame leaves no trace
    got = layout.encode(stamp_ns, rows)
    if not zeros and stamp_ns % 1_000_000_000 and stamp_ns >= 1_000_000_000:
        assert got == _sdk_transforms(frames, stamp_ns, rows)  # the SDK leaves out only zeros
    # read back as a receiver does: every transform, every field
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    transforms = _fields(got)
    assert [k for k, _ in transforms] == [1] * n
    for (_, body), (parent, child), row in zip(transforms, frames, rows):
        fields = dict(_fields(body))  # type: ignore[arg-type]
        stamp = dict(_fields(fields[1]))  # type: ignore[arg-type]
        assert (stamp.get(1, 0), stamp.get(2, 0)) == (sec, nsec)
        assert fields[2] == parent.encode() and fields[3] == child.encode()
        vector = [v for _, v in _fields(fields[4])]  # type: ignore[arg-type]
        quaternion = [v for _, v in _fields(fields[5])]  # type: ignore[arg-type]
        assert vector + quaternion == row.tolist()

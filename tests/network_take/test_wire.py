"""The pose message, the take-control commands and the show file, without a network."""

from __future__ import annotations

import json
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from puppet.clock import ManualClock
from puppet.errors import ConfigError
from puppet.network import control as control_mod
from puppet.network.control import TakeControl, TakeControlOptions, parse_command
from puppet.network.pose import PoseError, decode_pose, encode_pose
from puppet.network.session import SHARED
from puppet.network.show import Child, ShowSection, StationEntry, load_show
from puppet.sink import Event, SinkContext, Tick

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


@given(
    st.integers(0, 2**63 - 1),
    st.floats(-1e9, 1e9),
    st.lists(floats, max_size=64),
    st.lists(floats, max_size=16),
)
def test_pose_round_trips_bit_for_bit(
    tick: int, t: float, q: list[float], targets: list[float]
) -> None:
    frame = decode_pose(encode_pose(tick, t, 123.5, np.array(q), np.array(targets)), 7.0)
    assert frame.tick == tick and frame.t == t and frame.wall == 123.5 and frame.received == 7.0
    assert np.array_equal(frame.q, np.array(q, dtype=float), equal_nan=True)
    assert np.array_equal(frame.targets, np.array(targets, dtype=float), equal_nan=True)


@given(st.binary(max_size=200))
def test_any_bytes_decode_or_fail_with_one_pose_error(data: bytes) -> None:
    try:
        decode_pose(data)
    except PoseError as exc:
        assert "\n" not in str(exc) and "pose message" in str(exc)


def test_a_damaged_pose_says_which_byte() -> None:
    good = encode_pose(1, 2.0, 3.0, np.zeros(4), np.zeros(2))
    with pytest.raises(PoseError, match="bytes 0-3"):
        decode_pose(b"XXXX" + good[4:])
    with pytest.raises(PoseError, match="byte 4"):
        decode_pose(good[:4] + b"\x09" + good[5:])
    with pytest.raises(PoseError, match="says"):
        decode_pose(good[:-8])


@given(st.binary(max_size=100) | st.text(max_size=100).map(str.encode))
def test_control_parser_takes_only_commands(data: bytes) -> None:
    out = parse_command(data)
    assert out is None or out["cmd"] in control_mod.COMMANDS


class FakeEntity:
    def __init__(self, key: str, callback: Any = None) -> None:
        self.key, self.callback = key, callback
        self.puts: list[bytes] = []

    def put(self, payload: bytes) -> None:
        self.puts.append(payload)

    def undeclare(self) -> None:
        pass


class FakeSession:
    def __init__(self) -> None:
        self.entities: list[FakeEntity] = []

    def declare_publisher(self, key: str, **kwargs: Any) -> FakeEntity:
        self.entities.append(FakeEntity(key))
        return self.entities[-1]

    def declare_subscriber(self, key: str, callback: Any) -> FakeEntity:
        self.entities.append(FakeEntity(key, callback))
        return self.entities[-1]


class FakeSample:
    def __init__(self, key: str, payload: bytes) -> None:
        self.key_expr = key
        self.payload = type("P", (), {"to_bytes": lambda _self: payload})()


def _control(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, lead: bool | None, config: str
) -> tuple[TakeControl, FakeSession, list[Event]]:
    from puppet.config import load
    from puppet.rig import JointKind, JointSpec, Skeleton

    path = tmp_path / "c.toml"
    path.write_text(textwrap.dedent(config))
    cfg = load(path)
    session = FakeSession()
    monkeypatch.setattr(control_mod, "acquire_shared", lambda config: session)
    monkeypatch.setattr(SHARED, "release", lambda s: None)
    posted: list[Event] = []
    sk = Skeleton([JointSpec("root", None, (0, 0, 0), JointKind.BALL)])
    ctx = SinkContext(sk, lambda: [], [], cfg, lambda cb: None, posted.append)
    sink = TakeControl("take", TakeControlOptions(lead=lead, repeat_s=1.0), ManualClock(100.0))
    sink.start(ctx)
    return sink, session, posted


STATION = """
[rig]
name = "r"
[[rig.joints]]
name = "root"
kind = "ball"
[network]
stage = "show1"
station = "face"
connect = ["tcp/127.0.0.1:7447"]
[record]
dir = "takes"
"""


def _tick(index: int, t: float, events: tuple[Event, ...]) -> Tick:
    z = np.zeros(0)
    return Tick(index, t, z, np.zeros((0, 4, 4)), z, z, np.zeros(0, dtype=bool), (), events)


def test_the_lead_publishes_takes_and_markers_not_requests(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    sink, session, _ = _control(monkeypatch, tmp_path, True, STATION.replace("face", "stage"))
    assert sink.lead and session.entities[0].key == "puppet/show1/stage/control"
    sink.consume(_tick(0, 1.0, (Event("record.start", 1.0),)))  # a request, not a take
    sink.consume(_tick(1, 1.01, (Event("record.start", 1.01, {"take": "t1", "name": "t1"}),)))
    sink.consume(_tick(2, 1.5, (Event("marker", 1.5, {"label": "key"}),)))
    sink.consume(_tick(3, 2.2, ()))  # a second on: the running take is repeated
    sink.consume(_tick(4, 2.3, (Event("marker", 2.3, {"label": "x", "remote": "other"}),)))
    sink.close()  # the stop the recorder sends after the loop: published here
    sent = [json.loads(m) for m in session.entities[0].puts]
    assert [m["cmd"] for m in sent] == ["record.start", "marker", "record.start", "record.stop"]
    assert sent[0]["take"] == "t1" and sent[0]["t"] == 1.01 and sent[0]["from"] == "stage"
    assert sent[1]["data"] == {"label": "key"}
    assert sent[2]["data"].get("repeat") is True and sent[3]["take"] == "t1"


def test_a_follower_records_the_stage_take_once(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    sink, session, posted = _control(monkeypatch, tmp_path, None, STATION)
    assert not sink.lead and session.entities[0].key == "puppet/show1/*/control"
    on = session.entities[0].callback

    def send(station: str, **message: Any) -> None:
        on(FakeSample(f"puppet/show1/{station}/control", json.dumps(message).encode()))

    send("stage", cmd="record.start", take="t1", t=99.9, **{"from": "stage"})
    send(
        "stage", cmd="record.start", take="t1", t=100.9, data={"repeat": True}, **{"from": "stage"}
    )
    send("face", cmd="record.stop", take="t1", t=101.0, **{"from": "face"})  # its own key: ignored
    send("stage", cmd="marker", take="", t=101.2, data={"label": "cue"}, **{"from": "stage"})
    on(FakeSample("puppet/show1/stage/control", b"not json"))
    send("stage", cmd="record.stop", take="t1", t=102.0, **{"from": "stage"})
    send("stage", cmd="record.stop", take="t1", t=102.1, **{"from": "stage"})  # once is enough
    kinds = [e.kind for e in posted]
    assert kinds == ["record.start", "take.sync", "marker", "record.stop"]
    assert posted[0].data["name"] == "t1"
    sync = posted[1].data
    assert sync["offset_s"] == pytest.approx(100.0 - 99.9) and sync["station"] == "face"
    assert posted[2].data["label"] == "cue" and sink.ignored == 2


def test_a_restarted_follower_does_not_overwrite_its_first_part(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _, session, posted = _control(monkeypatch, tmp_path, None, STATION)
    (tmp_path / "takes").mkdir()
    (tmp_path / "takes" / "t1.mcap").write_bytes(b"")
    message = {
        "cmd": "record.start",
        "take": "t1",
        "t": 1.0,
        "from": "stage",
        "data": {"repeat": True},
    }
    session.entities[0].callback(
        FakeSample("puppet/show1/stage/control", json.dumps(message).encode())
    )
    assert posted[0].data["name"] == "t1-r2" and posted[1].data["late"] is True


def test_show_file_errors_name_the_key(tmp_path: Path) -> None:
    (tmp_path / "stage.toml").write_text("")
    bad = {
        '[show]\nstage = "stage.toml"\n[[show.stations]]\nname = "a"\nconfig = "nope.toml"\n': (
            "show.stations[0].config"
        ),
        'stage = "stage.toml"\n': "one [show] table",
        '[show]\nstage = "missing.toml"\n': "show.stage",
        '[show]\nstage = "stage.toml"\nrestarts = 3\n': "restarts",
        '[show]\nstage = "stage.toml"\n[[show.stations]]\nname = "a"\nconfig = "stage.toml"\n'
        '[[show.stations]]\nname = "a"\nconfig = "stage.toml"\n': "show.stations[1].name",
        '[show]\nstage = "stage.toml"\n[daemon]\n': "daemon",
    }
    for text, where in bad.items():
        (tmp_path / "show.toml").write_text(text)
        with pytest.raises(ConfigError) as info:
            load_show(tmp_path / "show.toml")
        assert where in str(info.value) and "\n" not in str(info.value), str(info.value)


def test_a_dying_station_is_reported_restarted_then_given_up(tmp_path: Path) -> None:
    show = ShowSection(stage=tmp_path / "s.toml", max_restarts=2, restart_delay_s=0.0)
    log = tmp_path / "log.txt"
    with log.open("w") as out:
        child = Child(StationEntry("face", tmp_path / "face.toml"), show, out)
        child.command = lambda: [sys.executable, "-c", "print('boom: no pad'); raise SystemExit(3)"]  # type: ignore[method-assign]
        child.start()
        deadline = time.monotonic() + 30
        while not child.gave_up and time.monotonic() < deadline:
            child.poll(time.monotonic())
            time.sleep(0.05)
    text = log.read_text()
    assert child.gave_up and child.restarts == 2 and child.exits == [3, 3, 3]
    assert "[face] exited with code 3: boom: no pad; restarting" in text
    assert "not restarted (2 restarts): the show goes on" in text


def test_stopping_a_station_sends_sigint_first(tmp_path: Path) -> None:
    show = ShowSection(stage=tmp_path / "s.toml", stop_timeout_s=10.0)
    script = (
        "import signal, sys, time\n"
        "signal.signal(signal.SIGINT, lambda *a: (print('finishing take', flush=True), sys.exit(0)))\n"
        "print('up', flush=True)\n"
        "time.sleep(60)\n"
    )
    with (tmp_path / "log.txt").open("w") as out:
        child = Child(StationEntry("arms", tmp_path / "arms.toml"), show, out)
        child.command = lambda: [sys.executable, "-c", script]  # type: ignore[method-assign]
        child.start()
        deadline = time.monotonic() + 20
        while "up" not in child.tail and time.monotonic() < deadline:
            time.sleep(0.05)
        child.stop()
    time.sleep(0.2)
    assert child.exits == [0] and "finishing take" in (tmp_path / "log.txt").read_text()


def test_a_station_with_a_bad_config_is_not_restarted(tmp_path: Path) -> None:
    show = ShowSection(stage=tmp_path / "s.toml", max_restarts=5, restart_delay_s=0.0)
    with (tmp_path / "log.txt").open("w") as out:
        child = Child(StationEntry("face", tmp_path / "face.toml"), show, out)
        child.command = lambda: [sys.executable, "-c", "print('config error: x'); exit(2)"]  # type: ignore[method-assign]
        child.start()
        deadline = time.monotonic() + 30
        while not child.gave_up and time.monotonic() < deadline:
            child.poll(time.monotonic())
            time.sleep(0.05)
    assert child.gave_up and child.restarts == 0
    assert "not restarted (its config or options are wrong)" in (tmp_path / "log.txt").read_text()


def test_puppet_show_checks_every_config_first(tmp_path: Path, repo: Path) -> None:
    import subprocess

    (tmp_path / "stage.toml").write_text((repo / "configs" / "gamepad.toml").read_text())
    (tmp_path / "demo.toml").write_text((repo / "configs" / "demo.toml").read_text())
    (tmp_path / "face.toml").write_text("[daemon]\nrate_hz = -1\n")
    (tmp_path / "show.toml").write_text(
        '[show]\nstage = "stage.toml"\n[[show.stations]]\nname = "face"\nconfig = "face.toml"\n'
    )
    run = subprocess.run(
        [sys.executable, "-m", "puppet", "show", str(tmp_path / "show.toml"), "--duration", "1"],
        capture_output=True, text=True, timeout=120,
        env={"PYTHONPATH": str(repo), "PUPPET_PURE": "1", "PATH": "/usr/bin:/bin"},
    )  # fmt: skip
    assert run.returncode == 2 and "face.toml" in run.stderr and "rate_hz" in run.stderr
    assert "[face] started" not in run.stderr and run.stderr.count("\n") == 1, run.stderr


def test_remote_commands_fail_in_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    from puppet.cli import main

    with pytest.raises(SystemExit) as info:
        main(["view", "--stage", "bad name"])
    assert info.value.code == 2
    with pytest.raises(SystemExit):
        main(["record", "--stage", "s", "--connect", "nowhere", "--out", "x"])
    capsys.readouterr()
    # nobody there: port 9 on loopback (discard) has no zenoh peer
    code = main(["view", "--stage", "empty", "--connect", "tcp/127.0.0.1:9", "--wait", "0.5"])
    err = capsys.readouterr().err
    assert code == 1 and err.count("\n") == 1 and "no stage answered" in err, err

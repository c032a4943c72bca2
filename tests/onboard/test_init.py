"""``puppet init``: a starter config that `puppet check` passes and that moves the puppet."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import tomlkit

from puppet.cli import main
from puppet.config import load
from puppet.daemon import Daemon

REPO = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(REPO), PUPPET_PURE="1")


def puppet(*args: str, timeout: float = 90) -> subprocess.CompletedProcess[str]:
    out = subprocess.run(
        [sys.executable, "-m", "puppet", *args],
        capture_output=True, text=True, env=ENV, timeout=timeout,
    )  # fmt: skip
    assert "Traceback" not in out.stderr, out.stderr
    return out


def moved_dofs(config: Path, seconds: float = 1.5) -> np.ndarray:
    """How far each degree of freedom travelled while the daemon ran."""
    daemon = Daemon(load(config))
    daemon.start()
    poses = []
    try:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            tick = daemon.mailbox.get()
            if tick is not None:
                poses.append(np.array(tick.q))
            time.sleep(0.05)
    finally:
        daemon.stop()
    q = np.array(poses)
    return q.max(axis=0) - q.min(axis=0)


@pytest.mark.slow
def test_init_for_mocks_writes_a_config_that_checks_and_moves(tmp_path: Path) -> None:
    out = puppet(
        "init", str(tmp_path), "--mock", "hid,dynamixel", "--only-mocks", "--listen-s", "0.3"
    )
    assert out.returncode == 0, out.stderr
    config = tmp_path / "puppet.toml"
    assert "wrote" in out.stdout and (tmp_path / "demo-rig.toml").is_file()
    text = config.read_text()
    doc = tomlkit.parse(text)
    assert [d["name"] for d in doc["devices"]] == ["pad0", "waldo"]
    assert doc["devices"][0]["options"]["vid"] == 0x054C  # a match rule, not a path
    assert doc["record"]["dir"] == "takes"
    bound = {b["channel"] for b in doc["bindings"]}
    assert {"pad0/right_x", "waldo/1/position", "waldo/3/position"} <= bound
    assert "# [[bindings]]   # pad0/cross (button)" in text  # the rest: commented, one per channel
    assert all(b["smoothing"]["kind"] == "one_euro" for b in doc["bindings"])
    check = puppet("check", str(config))
    assert check.returncode == 0 and "ok" in check.stdout
    run = puppet("run", str(config), "--headless", "--duration", "1.5", "--json")
    assert run.returncode == 0, run.stderr
    import json

    summary = json.loads(run.stdout)
    assert {d["name"]: d["health"] for d in summary["devices"]} == {"pad0": "ok", "waldo": "ok"}
    assert all(d["samples"] > 0 for d in summary["devices"])
    travel = moved_dofs(config)
    assert (travel > np.radians(1.0)).sum() >= 3  # several joints moved by more than a degree


def test_init_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "puppet.toml").write_text("# mine\n")
    assert main(["init", str(tmp_path), "--only-mocks"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--force" in err
    assert (tmp_path / "puppet.toml").read_text() == "# mine\n"


def test_init_with_nothing_found_still_checks(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["init", str(tmp_path), "--only-mocks", "--listen-s", "0.05"]) == 0
    assert "no usable device" in capsys.readouterr().out
    cfg = load(tmp_path / "puppet.toml")
    assert cfg.devices == () or len(cfg.devices) == 0


def test_init_force_onto_a_character(tmp_path: Path) -> None:
    (tmp_path / "puppet.toml").write_text("# old\n")
    hero = REPO / "configs" / "characters" / "blockman.vrm"
    code = main(["init", str(tmp_path), "--force", "--only-mocks", "--mock", "serial",
                 "--character", str(hero), "--listen-s", "0.3"])  # fmt: skip
    assert code == 0
    doc = tomlkit.parse((tmp_path / "puppet.toml").read_text())
    assert str(doc["rig"]["file"]).endswith("blockman.vrm")
    targets = [b["target"] for b in doc["bindings"]]
    assert targets[0] == "Head.y" and len(targets) == 4  # the four pots
    load(tmp_path / "puppet.toml")


def test_init_missing_character_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["init", str(tmp_path), "--only-mocks", "--character", "nope.vrm"]) == 2
    err = capsys.readouterr().err
    assert "nope.vrm" in err and "Traceback" not in err
    assert not (tmp_path / "puppet.toml").exists()

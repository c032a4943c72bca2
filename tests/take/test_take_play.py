"""``puppet play``: a layered pass set up from ``[record.pass]`` in a config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from puppet.cli import main
from puppet.errors import ConfigError
from puppet.rig import JointKind, JointSpec, Skeleton
from puppet.take.convert import write_solved_take
from puppet.take.reader import read_take

CONFIG = """
[daemon]
rate_hz = 200

[rig]
name = "leg"

[[rig.joints]]
name = "hip"
kind = "hinge"
axis = [1.0, 0.0, 0.0]
offset = [0.0, 1.0, 0.0]

[[rig.joints]]
name = "knee"
parent = "hip"
kind = "hinge"
axis = [1.0, 0.0, 0.0]
offset = [0.0, -0.5, 0.0]

[[devices]]
name = "d"
driver = "signal"
[devices.options]
channels = [{ name = "x", kind = "keys", keys = [[0, 0.5], [1000, 0.5]] }]

[[bindings]]
target = "knee"
channel = "d/x"
calibrate = { in_min = -1.0, in_max = 1.0, out_min = -60.0, out_max = 60.0 }

[record]
dir = "takes"

[record.pass]
take = "base.mcap"
arm = ARM
punch_in = 0.3
pre_roll = 0.1
crossfade = 0.1
"""


def _setup(tmp_path: Path, arm: str = '["knee"]', extra: str = "") -> Path:
    sk = Skeleton(
        [
            JointSpec("hip", None, (0.0, 1.0, 0.0), JointKind.HINGE),
            JointSpec("knee", "hip", (0.0, -0.5, 0.0), JointKind.HINGE),
        ]
    )
    times = np.arange(0.0, 1.0001, 0.01)
    if not (tmp_path / "base.mcap").exists():
        q = np.full((len(times), 2), 0.2)
        write_solved_take(tmp_path / "base.mcap", sk, times, q, name="base")
    config = tmp_path / "pass.toml"
    config.write_text(CONFIG.replace("ARM", arm) + extra)
    return config


def test_config_pass_layers_and_records_the_composite(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    config = _setup(tmp_path)
    assert main(["check", str(config)]) == 0
    assert main(["play", "--config", str(config), "--headless"]) == 0
    assert "recorded" in capsys.readouterr().out
    takes = sorted((tmp_path / "takes").glob("*.mcap"))
    assert len(takes) == 1
    take = read_take(takes[0])
    hip, knee = take.dof("hip"), take.dof("knee")
    assert len(hip) > 20
    assert np.allclose(hip, 0.2)  # unarmed: the take, all along
    live = np.radians(30.0)
    assert np.isclose(knee[0], 0.2)  # pre-roll: the take
    assert np.any(np.isclose(knee, live))  # punched in: live
    assert np.all((knee >= 0.2 - 1e-9) & (knee <= live + 1e-9))  # the fades stay between


def test_flags_override_the_config_pass(tmp_path: Path) -> None:
    config = _setup(tmp_path)
    out = tmp_path / "elsewhere"
    code = main(
        ["play", "--config", str(config), "--headless", "--arm", "hip", "--record", str(out)]
    )
    assert code == 0
    take = read_take(next(out.glob("*.mcap")))
    assert np.allclose(take.dof("knee"), 0.2)  # knee no longer armed: the take
    assert not (tmp_path / "takes").exists()


def test_pass_section_mistakes_are_config_errors(tmp_path: Path) -> None:
    from puppet.config import load

    with pytest.raises(ConfigError, match="did you mean 'knee'"):
        load(_setup(tmp_path, '["kne"]'))
    with pytest.raises(ConfigError, match="punch_out"):
        load(_setup(tmp_path, '["knee"]', "punch_out = 0.1\n"))
    with pytest.raises(ConfigError, match="arm"):
        load(_setup(tmp_path, "[]"))
    load(_setup(tmp_path, '["d/x", "hip"]'))  # channels are checked at play time
    assert main(["play", "--headless"]) == 2
    plain = tmp_path / "plain.toml"
    plain.write_text(CONFIG.split("[record]")[0])
    assert main(["play", "--config", str(plain), "--headless"]) == 2

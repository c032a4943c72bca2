"""Key expressions and the [network] section: names, safe defaults, one-line errors."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from puppet.config import load
from puppet.network import keys
from puppet.network.section import NetworkSection
from puppet.network.session import zenoh_config
from tests.configs import ARM_RIG, error_of, write

NAMES = st.from_regex(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,20}", fullmatch=True)


@given(NAMES, NAMES, st.sampled_from(keys.KINDS))
def test_every_key_parses_back(stage: str, station: str, kind: str) -> None:
    key = getattr(keys, kind)(stage, station)
    assert key == f"puppet/{stage}/{station}/{kind}"
    assert keys.parse(key) == (stage, station, kind)


@pytest.mark.parametrize("bad", ["", "a/b", "*", "**", "a*", "$x", "a?b", "a#b", " a", "ü"])
def test_names_that_would_escape_their_key_are_refused(bad: str) -> None:
    assert not keys.valid_name(bad)
    with pytest.raises(ValueError, match="not a valid"):
        keys.channels("show", bad)
    assert keys.parse(f"puppet/show/{bad}/channels") is None


def test_every_station_is_one_chunk_wildcard() -> None:
    assert keys.every_station("show1", "health") == "puppet/show1/*/health"
    with pytest.raises(ValueError):
        keys.every_station("show1", "nonsense")


def _network(tmp_path: Path, body: str) -> NetworkSection:
    config = load(write(tmp_path, ARM_RIG + "\n[network]\n" + body))
    section = config.sections["network"]
    assert isinstance(section, NetworkSection)
    return section


def test_defaults_are_loopback_and_no_scouting(tmp_path: Path) -> None:
    s = _network(tmp_path, 'stage = "show1"\n')
    assert s.listen_endpoints == ("tcp/127.0.0.1:7447",)
    assert not s.scouting and s.mode == "peer" and s.station == "stage"
    z = zenoh_config(s)
    assert z.get_json("listen/endpoints") == '["tcp/127.0.0.1:7447"]'
    assert z.get_json("scouting/multicast/enabled") == "false"
    assert z.get_json("scouting/gossip/enabled") == "false"


def test_a_connecting_station_listens_nowhere_unless_told(tmp_path: Path) -> None:
    s = _network(tmp_path, 'stage = "s"\nstation = "arms"\nconnect = ["tcp/10.0.0.2:7447"]\n')
    assert s.listen_endpoints == ()
    s = _network(
        tmp_path, 'stage = "s"\nconnect = ["tcp/10.0.0.2:7447"]\nlisten = ["tcp/0.0.0.0:7448"]\n'
    )
    assert s.listen_endpoints == ("tcp/0.0.0.0:7448",)


def test_tls_paths_are_relative_to_the_config(tmp_path: Path) -> None:
    for name in ("ca.pem", "me.pem", "me.key"):
        (tmp_path / name).write_text("x")
    s = _network(
        tmp_path,
        'stage = "s"\nlisten = ["tls/127.0.0.1:7447"]\n'
        '[network.tls]\nroot_ca = "ca.pem"\ncert = "me.pem"\nkey = "me.key"\nmtls = true\n',
    )
    assert s.tls is not None and s.tls.root_ca == tmp_path / "ca.pem"
    z = zenoh_config(s)
    assert z.get_json("transport/link/tls/enable_mtls") == "true"
    assert str(tmp_path / "me.key") in z.get_json("transport/link/tls/listen_private_key")


@pytest.mark.parametrize(
    ("body", "key", "expected"),
    [
        ('station = "a"', "network.stage", "required key missing"),
        ('stage = "a/b"', "network.stage", "a name of letters"),
        ('stage = "s"\nmode = "router"', "network.mode", "one of 'peer', 'client'"),
        ('stage = "s"\nconnect = ["127.0.0.1:7447"]', "network.connect[0]", "an endpoint"),
        ('stage = "s"\nmode = "client"', "network.connect", "a router endpoint"),
        ('stage = "s"\nlisten = ["tls/127.0.0.1:1"]', "network.tls.root_ca", "a CA certificate"),
        ('stage = "s"\naccept = ["ok", "no/pe"]', "network.accept[1]", "a station name"),
        (
            'stage = "s"\n[network.tls]\nroot_ca = "missing.pem"',
            "network.tls.root_ca",
            "existing PEM",
        ),
        ('stage = "s"\n[network.tls]\nmtls = true', "network.tls.cert", "a PEM file"),
        ('stage = "s"\nscoutin = true', "network.scoutin", "did you mean 'scouting'"),
    ],
)
def test_bad_sections_fail_in_one_line(tmp_path: Path, body: str, key: str, expected: str) -> None:
    message = error_of(tmp_path, ARM_RIG + "\n[network]\n" + body + "\n")
    assert "\n" not in message
    assert key in message and expected in message, message


def test_station_driver_options_are_checked(tmp_path: Path) -> None:
    device = '\n[[devices]]\nname = "arms"\ndriver = "station"\n[devices.options]\n'
    message = error_of(tmp_path, ARM_RIG + device + 'station = "a*"\n')
    assert "devices[0].options.station" in message and "\n" not in message
    message = error_of(tmp_path, ARM_RIG + device + 'station = "a"\nchannels = ["x"]\n')
    assert "devices[0].options.channels[0]" in message


STATION_DEVICE = """
[network]
stage = "s"
[[devices]]
name = "arms"
driver = "station"
[devices.options]
station = "arms"
"""
BINDING = '\n[[bindings]]\nchannel = "arms/waldo/3/position"\ntarget = "arm"\n'


def test_bindings_to_remote_channels_are_checked_only_when_listed(tmp_path: Path) -> None:
    load(write(tmp_path, ARM_RIG + STATION_DEVICE + BINDING))  # unknown until the station speaks
    listed = STATION_DEVICE + 'channels = ["waldo/3/position", "waldo/4/position"]\n'
    load(write(tmp_path, ARM_RIG + listed + BINDING))
    message = error_of(tmp_path, ARM_RIG + listed + BINDING.replace("3/position", "9/position"))
    assert "bindings[0].channel" in message and "arms/waldo/9/position" in message


def test_a_station_output_needs_a_network_section(tmp_path: Path) -> None:
    message = error_of(tmp_path, ARM_RIG + '\n[[outputs]]\nname = "net"\nkind = "station"\n')
    assert "network" in message and "station output" in message and "\n" not in message

"""TLS and mutual TLS through Zenoh's own TLS transport, with certificates made here."""

from __future__ import annotations

import shutil
import threading
from pathlib import Path
from typing import Any

import pytest

from puppet.config import load
from puppet.daemon import Daemon
from puppet.network.section import NetworkSection, TlsSection
from puppet.network.session import close_session, open_session
from puppet.types import Health
from tests.network.certs import HAVE_CRYPTOGRAPHY, make_ca, make_cert, openssl_pki
from tests.network.net_helpers import (
    free_port,
    stage_config,
    start_station,
    station_config,
    stop,
    until,
)


def _openssl(directory: Path) -> dict[str, Any]:
    """The same PKI from the openssl commands docs/stations.md gives."""
    if shutil.which("openssl") is None:
        pytest.skip("neither cryptography nor the openssl command line")
    mine = openssl_pki(directory, "ca", ("stage", "arms"))
    (directory / "other").mkdir()
    other = openssl_pki(directory / "other", "other-ca", ("rogue",))

    def pair(cert: Path) -> tuple[Path, Path]:
        return cert, cert.with_suffix(".key")

    return {
        "ca": mine["ca"], "stage": pair(mine["stage"]), "arms": pair(mine["arms"]),
        "rogue": pair(other["rogue"]), "other_ca": other["ca"],
    }  # fmt: skip


@pytest.fixture
def pki(tmp_path: Path) -> dict[str, Any]:
    if not HAVE_CRYPTOGRAPHY:
        return _openssl(tmp_path)
    ca = make_ca(tmp_path)
    other = make_ca(tmp_path, "other-ca")
    return {
        "ca": ca[0],
        "stage": make_cert(tmp_path, "stage", ca),
        "arms": make_cert(tmp_path, "arms", ca),
        "rogue": make_cert(tmp_path, "rogue", other),
        "other_ca": other[0],
    }


def _delivers(listener: NetworkSection, dialer: NetworkSection, timeout: float = 10.0) -> bool:
    """Whether a put from the dialing session reaches a subscriber on the listening one."""
    got = threading.Event()
    a = open_session(listener)
    try:
        sub = a.declare_subscriber("puppet/t/x/events", lambda s: got.set())
        b = open_session(dialer)
        try:
            pub = b.declare_publisher("puppet/t/x/events")
            for _ in range(int(timeout / 0.1)):
                pub.put(b"hello")
                if got.wait(0.1):
                    break
        finally:
            close_session(b)
        sub.undeclare()
    finally:
        close_session(a)
    return got.is_set()


def _sides(
    pki: dict[str, Any],
    port: int,
    *,
    dial: str = "arms",
    ca: str = "ca",
    mtls: bool = True,
    host: str = "localhost",
) -> tuple[NetworkSection, NetworkSection]:
    cert, key = pki["stage"]
    listener = NetworkSection(
        stage="t", listen=(f"tls/127.0.0.1:{port}",),
        tls=TlsSection(root_ca=pki["ca"], cert=cert, key=key, mtls=mtls),
    )  # fmt: skip
    dcert, dkey = pki[dial] if dial else (None, None)
    dialer = NetworkSection(
        stage="t", station="arms", connect=(f"tls/{host}:{port}",),
        tls=TlsSection(root_ca=pki[ca], cert=dcert, key=dkey, mtls=mtls),
    )  # fmt: skip
    return listener, dialer


def test_tls_carries_samples(pki: dict[str, Any]) -> None:
    assert _delivers(*_sides(pki, free_port(), dial="", mtls=False))


def test_mtls_admits_a_station_with_a_certificate_of_the_ca(pki: dict[str, Any]) -> None:
    assert _delivers(*_sides(pki, free_port()))


def test_the_guides_openssl_certificates_work(tmp_path: Path) -> None:
    pki = _openssl(tmp_path)
    assert _delivers(*_sides(pki, free_port()))
    assert not _delivers(*_sides(pki, free_port(), dial="rogue"), timeout=1.5)


def test_mtls_refuses_a_station_without_a_certificate(pki: dict[str, Any]) -> None:
    listener, dialer = _sides(pki, free_port(), dial="")
    assert not _delivers(listener, dialer, timeout=1.5)


def test_mtls_refuses_a_certificate_of_another_ca(pki: dict[str, Any]) -> None:
    listener, dialer = _sides(pki, free_port(), dial="rogue")
    assert not _delivers(listener, dialer, timeout=1.5)


def test_a_station_refuses_a_stage_it_cannot_verify(pki: dict[str, Any]) -> None:
    listener, dialer = _sides(pki, free_port(), ca="other_ca", mtls=False, dial="")
    assert not _delivers(listener, dialer, timeout=1.5)


@pytest.mark.slow
def test_a_station_over_mtls_drives_the_stage(tmp_path: Path, pki: dict[str, Any]) -> None:
    port = free_port()
    cert, key = pki["arms"]
    tls = f'[network.tls]\nroot_ca = "{pki["ca"]}"\ncert = "{cert}"\nkey = "{key}"\nmtls = true\n'
    station = station_config(tmp_path, "arms", f'connect = ["tls/localhost:{port}"]\n{tls}')
    scert, skey = pki["stage"]
    stls = (
        f'[network.tls]\nroot_ca = "{pki["ca"]}"\ncert = "{scert}"\nkey = "{skey}"\nmtls = true\n'
    )
    stage = Daemon(
        load(stage_config(tmp_path, f'listen = ["tls/127.0.0.1:{port}"]\n{stls}', {"arms": ""}))
    )
    stage.start()
    proc = start_station(station)
    try:
        until(lambda: stage.pumps[0].status().health is Health.OK, 20, "the station over mTLS")
        assert "arms/sig/c0" in stage.channels.names()
    finally:
        stop(proc)
        stage.stop()

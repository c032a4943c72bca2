"""The ``[network]`` config section: this daemon's Zenoh session and its names.

Safe by default: the session listens on ``tcp/127.0.0.1:<port>`` only (a
station that ``connect`` s to a stage listens nowhere unless told), multicast
scouting is off, and TLS / mutual TLS come from Zenoh's own TLS transport
(``tls/host:port`` endpoints plus the ``[network.tls]`` files).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from puppet.config.schema import Where, opt, parse
from puppet.network.keys import valid_name

PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream")
DEFAULT_PORT = 7447  # Zenoh's own


@dataclass(frozen=True)
class TlsSection:
    """``[network.tls]``: PEM files (relative paths are relative to the config file).

    ``root_ca`` verifies the other side's certificate; ``cert`` / ``key`` are
    this side's (a listener always needs them; a connecting side needs them
    with ``mtls``). ``mtls = true`` makes both sides present certificates.
    """

    root_ca: Path | None = None
    cert: Path | None = None
    key: Path | None = None
    mtls: bool = False
    verify_name: bool = opt(True, doc="check the server certificate's name on connect")


@dataclass(frozen=True)
class NetworkSection:
    """``[network]``: ``stage`` names the show, ``station`` this daemon in it.

    ``accept`` lists the stations this daemon takes samples from as a stage
    (empty: exactly those its ``driver = "station"`` devices name).
    """

    stage: str
    station: str = opt("stage", doc="this daemon's name in the show")
    mode: Literal["peer", "client"] = "peer"
    listen: tuple[str, ...] | None = None  # None: tcp/127.0.0.1:<port> unless connecting
    connect: tuple[str, ...] = ()
    port: int = opt(DEFAULT_PORT, min=0, max=65535, doc="the default listen port")
    scouting: bool = opt(False, doc="multicast discovery of other sessions on the LAN")
    accept: tuple[str, ...] = ()
    tls: TlsSection | None = None

    @property
    def listen_endpoints(self) -> tuple[str, ...]:
        """Where the session listens: as configured, else loopback only (a client: nowhere)."""
        if self.mode == "client":
            return ()
        if self.listen is not None:
            return self.listen
        return () if self.connect else (f"tcp/127.0.0.1:{self.port}",)

    def accepts(self, station: str) -> bool:
        return not self.accept or station in self.accept

    def check(self, where: Where) -> None:
        for key, name in (("stage", self.stage), ("station", self.station)):
            if not valid_name(name):
                raise where.key(key).error("a name of letters, digits, '_', '.' or '-'", name)
        for i, name in enumerate(self.accept):
            if not valid_name(name):
                raise where.key("accept").index(i).error("a station name", name)
        if self.mode == "client" and self.listen:
            raise where.key("listen").error("no listen endpoints in client mode", self.listen)
        if self.mode == "client" and not self.connect:
            raise where.key("connect").error("a router endpoint to connect to in client mode", [])
        uses_tls = False
        for key, endpoints in (("listen", self.listen or ()), ("connect", self.connect)):
            for i, endpoint in enumerate(endpoints):
                proto, sep, address = endpoint.partition("/")
                if not sep or proto not in PROTOCOLS or not address:
                    raise (
                        where.key(key)
                        .index(i)
                        .error(f"an endpoint '<{'|'.join(PROTOCOLS)}>/<address>'", endpoint)
                    )
                uses_tls |= proto in ("tls", "quic")
        tls, tw = self.tls, where.key("tls")
        if uses_tls and (tls is None or tls.root_ca is None):
            raise tw.key("root_ca").error("a CA certificate for tls/quic endpoints", "nothing")
        if tls is None:
            return
        needs_own = (bool(self.listen) and uses_tls) or tls.mtls
        for key in ("root_ca", "cert", "key"):
            path = getattr(tls, key)
            if path is None:
                if key != "root_ca" and needs_own:
                    raise tw.key(key).error("a PEM file (a TLS listener or mtls needs one)", None)
                continue
            if not path.is_file():
                raise tw.key(key).error("an existing PEM file", str(path))


def parse_network_section(table: dict[str, Any], where: Where, skeleton: Any) -> NetworkSection:
    """Validate ``[network]``; TLS file paths are relative to the config file."""
    tls = table.get("tls") if isinstance(table, dict) else None
    if isinstance(tls, dict):
        base = where.base_dir
        tls = {
            k: (str(base / v) if k in ("root_ca", "cert", "key") and isinstance(v, str)
                and not Path(v).is_absolute() else v)
            for k, v in tls.items()
        }  # fmt: skip
        table = {**table, "tls": tls}
    return parse(NetworkSection, table, where)

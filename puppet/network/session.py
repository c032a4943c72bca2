"""A Zenoh session opened from a ``[network]`` section, with safe defaults.

``open_session`` / ``close_session`` for one session; ``SHARED`` holds the
process's one session for everything in a daemon that talks to the network
(the station output and every ``driver = "station"`` device): the daemon
``configure`` s it with the config's section, each user ``acquire`` s and
``release`` s it, and the last release closes it (an open session can keep
the interpreter from exiting).
"""

from __future__ import annotations

import json
import threading
from typing import Any

from puppet.errors import PuppetError
from puppet.network.section import NetworkSection


class NetworkError(PuppetError):
    """The session could not open (bad endpoint, port in use, TLS files refused)."""


def zenoh_config(section: NetworkSection) -> Any:
    """The ``zenoh.Config`` for a section (imports zenoh: needs ``eclipse-zenoh``)."""
    import zenoh

    config = zenoh.Config()

    def put(key: str, value: Any) -> None:
        config.insert_json5(key, json.dumps(value))

    put("mode", section.mode)
    put("listen/endpoints", list(section.listen_endpoints))
    put("listen/exit_on_failure", True)  # a port in use is an error, not a silent nothing
    put("connect/endpoints", list(section.connect))
    # A stage that is not up yet is dialled again and again, never a failed open
    # (and no connect/timeout_ms: in zenoh 1.10 a timeout of 0 ends the retries).
    put("connect/exit_on_failure", False)
    put(
        "connect/retry", {"period_init_ms": 250, "period_max_ms": 1000, "period_increase_factor": 2}
    )
    # Room for 16 batches at the priorities stations use (Zenoh's default is 2): a
    # starved send thread then delays a burst instead of dropping it.
    put("transport/link/tx/queue/size/real_time", 16)
    put("transport/link/tx/queue/size/interactive_high", 16)
    put("scouting/multicast/enabled", section.scouting)
    put("scouting/gossip/enabled", section.scouting or section.mode == "client")
    tls = section.tls
    if tls is not None:
        files: dict[str, Any] = {}
        if tls.root_ca is not None:
            files["root_ca_certificate"] = str(tls.root_ca)
        if tls.cert is not None and tls.key is not None:
            files["listen_certificate"] = str(tls.cert)
            files["listen_private_key"] = str(tls.key)
            files["connect_certificate"] = str(tls.cert)
            files["connect_private_key"] = str(tls.key)
        files["enable_mtls"] = tls.mtls
        files["verify_name_on_connect"] = tls.verify_name
        for key, value in files.items():
            put(f"transport/link/tls/{key}", value)
    return config


def open_session(section: NetworkSection) -> Any:
    """Open a ``zenoh.Session``; any failure is one :class:`NetworkError` line."""
    try:
        import zenoh
    except ImportError as exc:
        raise NetworkError(
            f"[network] needs eclipse-zenoh (pip install eclipse-zenoh): {exc}"
        ) from None
    try:
        return zenoh.open(zenoh_config(section))
    except Exception as exc:  # zenoh raises its own ZError with the reason
        where = ", ".join(section.listen_endpoints) or ", ".join(section.connect) or "no endpoint"
        raise NetworkError(f"zenoh session ({section.mode}, {where}): {_one_line(exc)}") from None


def close_session(session: Any) -> None:
    """Close a session; safe to call twice or on one that failed half-way."""
    if session is None:
        return
    try:
        if not session.is_closed():
            session.close()
    except Exception:  # closing a dead session must not take the caller with it
        pass


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text[:300] or type(exc).__name__


class SharedSession:
    """The process's one session per section: opened on the first ``acquire``, closed on the last release.

    A daemon started after another in the same process (tests, benchmarks) with
    another section gets its own session, even while the first one's last user
    is still letting go.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._section: NetworkSection | None = None
        self._open: dict[NetworkSection, tuple[Any, int]] = {}

    def configure(self, section: NetworkSection | None) -> None:
        """Set the section the session opens with (the daemon, from its config)."""
        with self._lock:
            self._section = section

    @property
    def section(self) -> NetworkSection | None:
        return self._section

    def acquire(self) -> Any:
        """The open session; raises :class:`NetworkError` (no section, or the open failed)."""
        with self._lock:
            section = self._section
            if section is None:
                raise NetworkError("no [network] section in the config (stage, station, endpoints)")
            session, users = self._open.get(section, (None, 0))
            if session is None or session.is_closed():
                session, users = open_session(section), 0
            self._open[section] = (session, users + 1)
            return session

    def release(self, session: Any) -> None:
        with self._lock:
            for section, (held, users) in list(self._open.items()):
                if held is session:
                    if users > 1:
                        self._open[section] = (held, users - 1)
                    else:
                        del self._open[section]
                        close_session(held)
                    return


SHARED = SharedSession()


def network_section(config: Any) -> NetworkSection | None:
    """A built config's ``[network]`` section, if it has one."""
    section = (getattr(config, "sections", None) or {}).get("network")
    return section if isinstance(section, NetworkSection) else None


def configure_shared(config: Any) -> NetworkSection | None:
    """Configure :data:`SHARED` from the config when nobody did yet (the daemon does at
    start; a sink started on its own, in a tool or a test, does it here)."""
    if SHARED.section is None:
        section = network_section(config)
        if section is not None:
            SHARED.configure(section)
    return SHARED.section


def acquire_shared(config: Any) -> Any:
    """The shared session, configured from the config when nobody did yet."""
    configure_shared(config)
    return SHARED.acquire()

"""Health of what runs beside the loop: one model for devices and outputs.

Devices (kept by the pump) and outputs (kept by each sink) report the same
states, :class:`~puppet.types.Health` (``ok``, ``stale``, ``offline``,
``fault``), with since-when, a one-line reason and counters; the status
display and the ``--json`` summary show both the same way.

:class:`HealthState` is the bookkeeping each output and each device's pump
embeds: it logs each transition once, and (for outputs) a fault schedules the
next retry with exponential back-off, so an output whose network, port or disk
fails keeps trying without flooding the log, and the daemon goes on.
"""

from __future__ import annotations

import logging
import threading
from dataclasses import dataclass
from typing import Any

from puppet.clock import Clock
from puppet.types import Health

log = logging.getLogger("puppet.health")


@dataclass(frozen=True, slots=True)
class OutputStatus:
    """A snapshot of one output's health and counters (the outputs' ``DeviceStatus``)."""

    name: str
    kind: str
    health: Health
    since: float
    detail: str
    errors: int
    retries: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "health": self.health.value,
            "detail": self.detail,
            "errors": self.errors,
            "retries": self.retries,
        }


class HealthState:
    """The health of one output (or device: ``role``) with the reason, counters and the
    retry back-off.

    Written by the output's own thread, read by any (``status``); a fault's
    ``retry_due`` turns true after a back-off that doubles up to
    ``backoff_max_s`` and starts over once the output is ``ok`` again.
    """

    def __init__(
        self,
        name: str,
        kind: str,
        clock: Clock,
        *,
        backoff_initial_s: float = 0.1,
        backoff_max_s: float = 5.0,
        role: str = "output",
    ) -> None:
        self.name = name
        self.kind = kind
        self.role = role
        self.clock = clock
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.errors = 0
        self.retries = 0
        self._lock = threading.Lock()
        self._health = Health.OFFLINE
        self._detail = "not started"
        self._since = clock.now()
        self._backoff = backoff_initial_s
        self._retry_at = 0.0

    @property
    def health(self) -> Health:
        return self._health

    @property
    def detail(self) -> str:
        return self._detail

    @property
    def since(self) -> float:
        return self._since

    def set(self, health: Health, detail: str = "") -> None:
        with self._lock:
            if health is not self._health:
                level = logging.WARNING if health is Health.FAULT else logging.INFO
                log.log(
                    level,
                    "%s %s: %s → %s%s",
                    self.role,
                    self.name,
                    self._health.value,
                    health.value,
                    f" ({detail})" if detail else "",
                )
                self._health = health
                self._since = self.clock.now()
            self._detail = detail

    def ok(self, detail: str = "") -> None:
        """Working: the back-off starts over."""
        self._backoff = self.backoff_initial_s
        self.set(Health.OK, detail)

    def fault(self, reason: str) -> None:
        """Failed with ``reason``: counted, shown, and retried after the back-off."""
        self.errors += 1
        self._retry_at = self.clock.now() + self._backoff
        self._backoff = min(2 * self._backoff, self.backoff_max_s)
        self.set(Health.FAULT, reason)

    def retry_due(self) -> bool:
        """Whether a faulted output should try again now (counts the retry when it should)."""
        if self._health is not Health.FAULT or self.clock.now() < self._retry_at:
            return False
        self.retries += 1
        return True

    def retry_in(self) -> float:
        """Seconds until the next retry is due (0 when not in fault)."""
        if self._health is not Health.FAULT:
            return 0.0
        return max(0.0, self._retry_at - self.clock.now())

    def status(self) -> OutputStatus:
        with self._lock:
            return OutputStatus(
                self.name,
                self.kind,
                self._health,
                self._since,
                self._detail,
                self.errors,
                self.retries,
            )

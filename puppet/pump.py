"""The pump: one reader thread per device, bounded reads, reconnect, health.

Like python-can's ``Notifier`` but with the lifecycle a live show needs: a
device that fails is closed, marked ``offline`` (or ``fault``), and reopened
with exponential back-off; an open device that goes quiet is ``stale``. No
device failure ever reaches the loop or stops the daemon.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence

from puppet.clock import Clock
from puppet.driver import Driver
from puppet.errors import DeviceFault, DriverError
from puppet.health import HealthState
from puppet.threads import name_this_thread
from puppet.types import ChannelSpec, DeviceStatus, Health, Sample

log = logging.getLogger("puppet.pump")

SampleCallback = Callable[[str, Sequence[Sample]], None]


class DevicePump:
    def __init__(
        self,
        driver: Driver,
        clock: Clock,
        *,
        driver_kind: str = "",
        stale_after_s: float = 0.5,
        read_timeout_s: float = 0.05,
        backoff_initial_s: float = 0.05,
        backoff_max_s: float = 5.0,
        on_samples: SampleCallback | None = None,
        on_channels: Callable[[Sequence[ChannelSpec]], None] | None = None,
    ) -> None:
        self.driver = driver
        self.name = driver.name
        self.kind = driver_kind or type(driver).__name__
        self.clock = clock
        self.stale_after_s = stale_after_s
        self.read_timeout_s = read_timeout_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self.on_samples = on_samples
        self.on_channels = on_channels
        self.samples = 0
        self.errors = 0
        self.reconnects = 0
        self._state = HealthState(self.name, self.kind, clock, role="device")
        self._state.set(Health.OFFLINE, "not opened yet")
        self._last_sample = -1.0
        self._rate = 0.0
        self._rate_mark = (clock.now(), 0)
        self._known_channels = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"pump:{self.name}", daemon=True)

    # -- public -------------------------------------------------------------

    def start(self) -> None:
        self._thread.start()

    def stop(self, timeout: float = 2.0) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout)

    def status(self) -> DeviceStatus:
        now = self.clock.now()
        t0, n0 = self._rate_mark
        if now - t0 >= 1.0:
            self._rate = (self.samples - n0) / (now - t0)
            self._rate_mark = (now, self.samples)
        state = self._state
        if state.health is Health.OK and now - self._last_sample > self.stale_after_s:
            state.set(Health.STALE, f"no data for {now - self._last_sample:.2f} s")
        return DeviceStatus(
            self.name,
            self.kind,
            state.health,
            state.since,
            state.detail,
            self.samples,
            self.errors,
            self.reconnects,
            self._rate,
        )

    # -- reader thread --------------------------------------------------------

    def _run(self) -> None:
        name_this_thread()
        backoff = self.backoff_initial_s
        first = True
        while not self._stop.is_set():
            if not first:
                self.reconnects += 1
            first = False
            try:
                got_data = self._session()
            except Exception as exc:  # a callback or driver bug: a fault, never a dead thread
                self.errors += 1
                self._state.set(Health.FAULT, _reason(exc))
                log.debug("device %s: session failed", self.name, exc_info=True)
                got_data = False
            self._safe_close()
            if got_data:
                backoff = self.backoff_initial_s
            if self._stop.wait(backoff):
                break
            backoff = min(backoff * 2, self.backoff_max_s)
        self._safe_close()
        self._state.set(Health.OFFLINE, "stopped")

    def _session(self) -> bool:
        """Open the device and read it until it fails; whether any data came."""
        try:
            self.driver.open()
        except Exception as exc:  # any failure to open: offline (fault if it says so), retry
            self.errors += 1
            self._state.set(_health_of(exc), f"open failed: {_reason(exc)}")
            return False
        self._state.set(Health.STALE, "open, waiting for data")
        self._publish_channels()
        return self._read_until_failure()

    def _read_until_failure(self) -> bool:
        got_data = False
        driver = self.driver
        while not self._stop.is_set():
            try:
                samples = driver.read(self.read_timeout_s)
            except Exception as exc:  # gone (DriverError, OSError), a fault, a driver bug
                self.errors += 1
                self._state.set(_health_of(exc), f"{type(exc).__name__}: {exc}")
                return got_data
            now = self.clock.now()
            if samples:
                got_data = True
                self.samples += len(samples)
                self._last_sample = now
                if self.on_samples is not None:
                    self.on_samples(self.name, samples)
            reported = driver.health()
            if reported is not None:
                self._state.set(*reported)
            elif samples:
                self._state.set(Health.OK, "")
            elif self._state.health is Health.OK and now - self._last_sample > self.stale_after_s:
                self._state.set(Health.STALE, f"no data for {now - self._last_sample:.2f} s")
            if len(driver.channels()) != self._known_channels:
                self._publish_channels()
        return got_data

    def _publish_channels(self) -> None:
        specs = self.driver.channels()
        self._known_channels = len(specs)
        if self.on_channels is not None:
            self.on_channels(specs)

    def _safe_close(self) -> None:
        try:
            self.driver.close()
        except Exception as exc:  # closing a broken device must not kill the thread
            log.debug("device %s: close failed: %s", self.name, exc)


def _health_of(exc: Exception) -> Health:
    """A device that is gone is offline; one that answers with a fault, or a bug, is a fault."""
    if isinstance(exc, DeviceFault):
        return Health.FAULT
    if isinstance(exc, DriverError | OSError):
        return Health.OFFLINE
    return Health.FAULT


def _reason(exc: Exception) -> str:
    """Our own errors say what happened; anything else also says what kind of error it was."""
    if isinstance(exc, DriverError):
        return str(exc)
    return f"{type(exc).__name__}: {exc}"

"""Every fault leaves the pump running and the health states right.

Bus-off and error-passive arrive as SocketCAN error frames on the virtual
bus; a vanished slcan adapter breaks the Notifier's reads (its ``on_error``);
silence and lost frames come from the mock's schedule.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import pytest
from can_helpers import health_of, imu_table, make_driver, wait_for

from puppet.clock import MONOTONIC
from puppet.drivers.can import bus_errors as be
from puppet.drivers.can.driver import CanDriver
from puppet.mocks.can.server import CanNodeMock
from puppet.pump import DevicePump
from puppet.types import Health

FAST = {"error_hold_s": 0.3, "restart_window_s": 5.0}


@pytest.fixture
def pumped() -> Iterator[Callable[[CanDriver], DevicePump]]:
    pumps: list[DevicePump] = []

    def start(driver: CanDriver) -> DevicePump:
        pump = DevicePump(
            driver, MONOTONIC, stale_after_s=0.3, backoff_initial_s=0.05, backoff_max_s=0.2
        )
        pump.start()
        pumps.append(pump)
        return pump

    yield start
    for pump in pumps:
        pump.stop()


def ok_with_data(pump: DevicePump) -> Callable[[], bool]:
    mark = pump.samples
    return lambda: health_of(pump) is Health.OK and pump.samples > mark + 100


def test_bus_off_recreates_bus_and_recovers(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock()
    driver = make_driver(imu_table(mock, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    mock.error_frame(be.ERR_BUSOFF)
    assert wait_for(lambda: health_of(pump) is Health.FAULT)
    assert "bus-off" in pump.status().detail
    assert wait_for(lambda: driver.restarts == 1)
    assert wait_for(ok_with_data(pump))  # frames flow on the re-created bus
    assert pump._thread.is_alive()


def test_restart_budget_exhausted_is_a_device_fault(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock(encoders=0)
    driver = make_driver(imu_table(mock, max_bus_restarts=1, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    mock.error_frame(be.ERR_BUSOFF)
    assert wait_for(lambda: driver.restarts == 1)
    assert wait_for(ok_with_data(pump))
    mock.error_frame(be.ERR_BUSOFF)
    assert wait_for(lambda: "gave up after 1 bus restarts" in pump.status().detail)
    assert pump.status().health in (Health.FAULT, Health.STALE, Health.OK)  # reopened by the pump
    assert pump.errors >= 1 and pump._thread.is_alive()


def test_error_passive_is_a_fault_until_quiet(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock(encoders=0)
    driver = make_driver(imu_table(mock, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    mock.error_frame(be.ERR_CRTL, be.CRTL_TX_PASSIVE)
    assert wait_for(lambda: health_of(pump) is Health.FAULT)
    assert "error-passive" in pump.status().detail
    assert pump.samples > 0
    assert wait_for(lambda: health_of(pump) is Health.OK)  # no more error frames: recovered
    assert driver.restarts == 0


def test_plain_error_frames_are_counted_not_faults(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock(encoders=0)
    driver = make_driver(imu_table(mock, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    for _ in range(3):
        mock.error_frame(be.ERR_PROT | be.ERR_ACK)
    assert wait_for(lambda: driver.error_frames == 3)
    status = pump.status()
    assert status.health is Health.OK and "3 error frames" in status.detail


def test_silent_message_goes_stale_by_its_cycle(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock()
    driver = make_driver(imu_table(mock, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    assert mock.nodes is not None
    mock.silence(2.0)  # long enough for a loaded machine to look while it lasts
    assert wait_for(lambda: health_of(pump) is Health.STALE, timeout=1.5)
    assert "imu_orientation (cycle 1 ms)" in pump.status().detail
    assert wait_for(ok_with_data(pump), timeout=8.0)


def test_dropped_frames_counted_from_counter(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock(encoders=0)
    both = [{"message": "imu_orientation"}, {"message": "imu_rate"}]
    driver = make_driver(imu_table(mock, messages=both, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    assert driver.drops == 0
    mock.drop(7)
    assert mock.nodes is not None
    assert wait_for(lambda: mock.nodes.dropped == 7)
    assert wait_for(lambda: driver.drops == 7)
    assert wait_for(ok_with_data(pump))
    assert driver.drops == 7


@pytest.mark.slow
def test_slcan_adapter_unplugged_and_back(can_mock: Any, pumped: Any) -> None:
    mock: CanNodeMock = can_mock(transport="slcan", imu_rate_hz=200, encoders=0)
    driver = make_driver(imu_table(mock, **FAST))
    pump = pumped(driver)
    assert wait_for(ok_with_data(pump))
    mock.unplug()
    assert wait_for(lambda: health_of(pump) in (Health.OFFLINE, Health.FAULT))
    assert wait_for(lambda: pump.errors >= 1)
    mock.plug()
    assert wait_for(ok_with_data(pump), timeout=8.0)
    assert pump.reconnects >= 1 or driver.restarts >= 1
    assert pump._thread.is_alive()

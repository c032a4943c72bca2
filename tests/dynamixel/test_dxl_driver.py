"""The encoder driver through the emulator with the real dynamixel-sdk port handler."""

from __future__ import annotations

import math

import pytest
from helpers import bus, driver, read_for, ticks_to_rad

from drivers.dynamixel.driver import DynamixelOptions, JointCalibration
from puppet.config.schema import Where, parse
from puppet.errors import ConfigError
from puppet.types import Health


@pytest.mark.parametrize("method", ["fast_sync", "sync", "bulk"])
def test_values_and_signed_conversion(method: str) -> None:
    with bus(ids="1-4") as mock:
        for i, ticks in zip(range(1, 5), [0, 2048, 4095, -1500]):
            mock.servo(i).position = float(ticks)
        drv = driver(mock, method=method)
        drv.open()
        try:
            assert drv.method == method
            got = read_for(drv, cycles=5)
        finally:
            drv.close()
    for i, ticks in zip(range(1, 5), [0, 2048, 4095, -1500]):
        values = got[f"waldo/{i}/position"]
        assert len(values) >= 4
        assert values[-1] == pytest.approx(ticks_to_rad(ticks))


def test_calibration_zero_direction_gear_and_extra_fields() -> None:
    with bus(ids="1-2") as mock:
        mock.servo(1).position = 3072.0
        mock.servo(2).position = 1024.0
        cal = {"1": JointCalibration(zero=1024.0, direction=-1, gear_ratio=2.0)}
        drv = driver(mock, joints=cal, read=("position", "velocity", "current"))
        drv.open()
        try:
            got = read_for(drv, cycles=3)
        finally:
            drv.close()
    # servo 1: 2048 ticks past zero = half a servo turn = a quarter joint turn, reversed
    assert got["waldo/1/position"][-1] == pytest.approx(-math.pi / 2)
    assert got["waldo/2/position"][-1] == pytest.approx(-math.pi / 2)
    assert got["waldo/1/velocity"][-1] == pytest.approx(0.0)
    assert "waldo/2/current" in got


def test_sine_motion_is_followed() -> None:
    with bus(ids="1", motion="sine", amplitude_deg=40.0, period_s=1.0) as mock:
        drv = driver(mock)
        drv.open()
        try:
            got = read_for(drv, seconds=0.6)["waldo/1/position"]
        finally:
            drv.close()
    span = max(got) - min(got)
    assert math.radians(40) < span <= math.radians(80) + 1e-6


def test_waldo_mode_turns_torque_off() -> None:
    with bus(ids="1-2") as mock:
        mock.servo(1).table[64] = 1
        drv = driver(mock)
        drv.open()
        drv.close()
        assert not mock.servo(1).torque


@pytest.mark.parametrize("kind", ["drop", "bad_crc", "bad_length"])
@pytest.mark.parametrize("method", ["fast_sync", "sync"])
def test_transient_faults_never_accept_a_wrong_value(kind: str, method: str) -> None:
    truth = {1: 1000.0, 2: 2100.0, 3: 3200.0}
    with bus(ids="1-3") as mock:
        for i, t in truth.items():
            mock.servo(i).position = t
        drv = driver(mock, method=method)
        drv.open()
        try:
            mock.inject(kind, 2, count=5)
            got = read_for(drv, cycles=30)
            status = drv.servo_status()
        finally:
            drv.close()
    for i, t in truth.items():
        values = got[f"waldo/{i}/position"]
        assert all(v == pytest.approx(ticks_to_rad(t)) for v in values), (i, set(values))
    assert status[2]["errors"] >= 1
    # errors land on the servo at fault (a loaded machine may time out the others now and then)
    assert status[2]["errors"] > max(status[1]["errors"], status[3]["errors"])
    assert len(got["waldo/2/position"]) >= 20  # back once the fault passed


def test_silent_servo_goes_stale_the_rest_keep_reading() -> None:
    with bus(ids="1-4") as mock:
        drv = driver(mock, retry_s=0.1)
        drv.open()
        try:
            read_for(drv, cycles=3)
            mock.inject("silent", 2, count=None)
            read_for(drv, cycles=10)  # it is found out and leaves the group
            got = read_for(drv, cycles=40)
            assert drv.servo_status()[2]["stale"]
            assert "waldo/2/position" not in got
            for i in (1, 3, 4):
                assert len(got[f"waldo/{i}/position"]) >= 38
            assert drv.health() == (Health.OK, "stale servos: [2]")
            mock.clear(2)
            got = read_for(drv, seconds=0.4)
            assert "waldo/2/position" in got
            assert not drv.servo_status()[2]["stale"]
        finally:
            drv.close()


def test_hardware_alert_puts_servo_in_fault() -> None:
    with bus(ids="1-3") as mock:
        drv = driver(mock)
        drv.open()
        try:
            read_for(drv, cycles=3)
            assert drv.health() is None
            mock.inject("alert", 3, value=0x20)
            got = read_for(drv, cycles=10)
            health = drv.health()
            assert health is not None and health[0] is Health.FAULT
            assert "servo 3" in health[1] and "overload" in health[1]
            assert len(got["waldo/1/position"]) == 10  # the rest of the bus reads on
            mock.clear(3)
            read_for(drv, cycles=3)
            assert drv.health() is None
        finally:
            drv.close()


def test_missing_servo_at_open_is_stale_not_fatal() -> None:
    with bus(ids="1-2") as mock:
        drv = driver(mock, ids="1-3", model="XM430-W350")
        drv.open()
        try:
            got = read_for(drv, cycles=5)
            assert drv.servo_status()[3]["stale"]
            assert len(got["waldo/1/position"]) == 5
        finally:
            drv.close()


def test_mixed_models_use_bulk_read() -> None:
    with bus(ids="1-3", models={"2": "XL-320"}) as mock:
        mock.servo(2).position = 700.0
        drv = driver(mock)
        drv.open()
        try:
            assert drv.method == "bulk"
            got = read_for(drv, cycles=3)
        finally:
            drv.close()
    assert got["waldo/2/position"][-1] == pytest.approx(
        (700 - 512) * 2 * math.pi / (1024 * 360 / 300)
    )


def test_options_are_validated() -> None:
    where = Where("test.toml", "devices[0].options")
    with pytest.raises(ConfigError, match="ids"):
        parse(DynamixelOptions, {"port": "x", "ids": "1-300"}, where)
    with pytest.raises(ConfigError, match="model"):
        parse(DynamixelOptions, {"port": "x", "model": "XM999"}, where)
    with pytest.raises(ConfigError, match="did you mean"):
        parse(DynamixelOptions, {"port": "x", "baudrate": 1}, where)
    opts = parse(
        DynamixelOptions, {"port": "x", "ids": [1, 2], "joints": {"2": {"direction": -1}}}, where
    )
    assert opts.joints["2"].direction == -1

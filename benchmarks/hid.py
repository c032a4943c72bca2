"""HID benchmark: DS4 report decode rate, and report → Sample latency through the mock.

Keys:

* ``hid_reports_per_s``: DS4 input reports decoded per second of CPU time
  (all 76 values of report 1, length and ID checked). Target ≥ 200,000.
  ``hid_reports_per_s_wall`` is the same by the wall clock, which on a shared
  VM includes time the hypervisor gave to others.
* ``hid_oracle_reports_per_s`` / ``hid_speedup_vs_oracle``: hid-tools (the
  GPL test oracle) decoding the same reports in the same run, same clock.
* ``hid_channel_reports_per_s``: what the driver does per report: decode,
  normalise the channels of a DS4 (profile names), hat x/y.
* ``hid_decode_vs_usb_hs_poll``: decode rate ÷ 8,000 reports/s, the most a
  high-speed USB device can deliver (1 kHz full speed; a DS4 sends ≈ 250 Hz).
* ``hid_read_to_sample_us_p50`` / ``_p99``: from the mock device queuing a
  report (1 kHz) to ``HidDriver.read`` returning its Samples;
  ``hid_handoff_floor_us_*`` is the same path without the driver (the mock's
  bare ``read``), i.e. what thread hand-off alone costs on this machine.
"""

from __future__ import annotations

import random
import threading
import time
from typing import Any

from drivers.hid.channels import plan_channels
from drivers.hid.decoder import Decoder
from drivers.hid.descriptor import parse_descriptor
from drivers.hid.driver import HidDriver, HidOptions
from drivers.hid.profiles import PROFILES
from mocks.hid.device import MockHidBackend
from mocks.hid.player import bundled_path, load_bundled, make_device
from puppet.clock import MONOTONIC

USB_HS_POLL_HZ = 8000.0


def _ds4_reports(n: int) -> list[bytes]:
    rng = random.Random(4)
    return [bytes([1]) + bytes(rng.getrandbits(8) for _ in range(63)) for _ in range(n)]


def _rate(fn: Any, reports: list[bytes], seconds: float, clock: Any = time.thread_time) -> float:
    """Best-of-3 reports/s of ``fn`` over ``reports``, timed by ``clock``.

    The default is this thread's CPU time: on a shared VM the hypervisor
    steals up to half the wall time (``st`` in top), which says nothing about
    the decoder. The wall-clock figure is reported beside it.
    """
    best = 0.0
    for _ in range(3):
        count, start, wall = 0, clock(), time.perf_counter()
        while time.perf_counter() - wall < seconds / 3:
            for r in reports:
                fn(r)
            count += len(reports)
        best = max(best, count / max(clock() - start, 1e-9))
    return best


def _oracle_rate(raw: bytes, reports: list[bytes], seconds: float) -> float | None:
    try:
        from hidtools.hid import ReportDescriptor  # GPL: dev-only oracle, never imported at runtime
    except ImportError:
        return None
    rdesc = ReportDescriptor.from_bytes(list(raw))
    lists = [list(r) for r in reports[:64]]

    def decode(data: list[int]) -> None:
        report = rdesc.get(data[0], len(data))
        assert report is not None
        for f in report.fields:
            f.get_values(data)

    return _rate(decode, lists, seconds)  # type: ignore[arg-type]


def _latency(duration: float, through_driver: bool) -> tuple[float, float, int]:
    """p50/p99 µs from a report queued (1 kHz producer) to its read returning.

    With ``through_driver`` the reader is ``HidDriver.read`` (decode, normalise,
    Samples); without, the bare hidapi-shaped ``read`` of the same mock: the
    floor set by thread hand-off on this machine, measured in the same run.
    """
    device = make_device(load_bundled("ds4"), b"mock://bench", serial="BENCH")
    backend = MockHidBackend([device])
    driver = HidDriver("pad0", HidOptions(serial="BENCH", repeat_s=0), MONOTONIC, backend=backend)
    driver.open()
    handle = backend.device()
    handle.open_path(b"mock://bench")
    report = _ds4_reports(1)[0]
    pushed: list[float] = []
    stop = threading.Event()

    def produce() -> None:
        while not stop.is_set():
            pushed.append(time.perf_counter())
            device.push(report)
            time.sleep(0.001)

    def read_one() -> int:
        if through_driver:
            before = driver.reports
            driver.read(0.05)
            return driver.reports - before
        return 1 if handle.read(128, 50) else 0

    producer = threading.Thread(target=produce, daemon=True)
    latencies: list[float] = []
    seen = 0
    producer.start()
    end = time.perf_counter() + duration
    while time.perf_counter() < end:
        got = read_one()
        if got:
            done = time.perf_counter()
            latencies += [done - pushed[j] for j in range(seen, seen + got)]
            seen += got
    stop.set()
    producer.join()
    driver.close()
    handle.close()
    latencies.sort()
    if not latencies:
        return float("nan"), float("nan"), 0
    p50 = latencies[len(latencies) // 2]
    p99 = latencies[min(len(latencies) - 1, int(0.99 * len(latencies)))]
    return p50 * 1e6, p99 * 1e6, len(latencies)


def run(quick: bool = False) -> dict[str, float | int]:
    seconds = 0.6 if quick else 3.0
    raw = bundled_path("ds4").read_bytes()
    decoder = Decoder(parse_descriptor(raw))
    reports = _ds4_reports(256)
    rate = _rate(decoder.decode, reports, seconds)
    wall_rate = _rate(decoder.decode, reports, seconds / 3, time.perf_counter)

    plan = plan_channels(decoder, PROFILES["ds4"])[1]

    def to_channels(data: bytes) -> None:
        decoded = decoder.decode(data)
        assert decoded is not None
        plan.values(decoded[1], decoder)

    channel_rate = _rate(to_channels, reports, seconds / 2)
    out: dict[str, float | int] = {
        "hid_reports_per_s": round(rate),
        "hid_reports_per_s_wall": round(wall_rate),
        "hid_channel_reports_per_s": round(channel_rate),
        "hid_decode_vs_usb_hs_poll": round(rate / USB_HS_POLL_HZ, 2),
    }
    oracle = _oracle_rate(raw, reports, seconds / 3)
    if oracle:
        out["hid_oracle_reports_per_s"] = round(oracle)
        out["hid_speedup_vs_oracle"] = round(rate / oracle, 1)
    p50, p99, n = _latency(0.5 if quick else 2.5, through_driver=True)
    floor50, floor99, _ = _latency(0.3 if quick else 1.5, through_driver=False)
    out["hid_read_to_sample_us_p50"] = round(p50, 1)
    out["hid_read_to_sample_us_p99"] = round(p99, 1)
    out["hid_handoff_floor_us_p50"] = round(floor50, 1)
    out["hid_handoff_floor_us_p99"] = round(floor99, 1)
    out["hid_latency_reports"] = n
    return out


if __name__ == "__main__":
    import json

    print(json.dumps(run(), indent=2))

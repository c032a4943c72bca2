"""The newcomer's scripted flow, timed: devices → init → a moving puppet (``onboarding_s``)."""

from __future__ import annotations

import pytest

from puppet.benchmarks.onboarding import run


@pytest.mark.slow
def test_onboarding_flow_reaches_a_moving_puppet(capsys: pytest.CaptureFixture[str]) -> None:
    figures = run(quick=True)
    assert figures["onboarding_moved"] is True  # the flow itself must work; its time is reported
    with capsys.disabled():
        print(f"\nonboarding_s = {figures['onboarding_s']} s ({figures})")

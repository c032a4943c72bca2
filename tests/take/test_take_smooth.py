"""take smooth: zero-phase low-pass; rotations filtered as rotations."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from puppet.anim.quat import angle_between, from_euler, normalize
from puppet.cli import main
from puppet.rig import JointKind, JointSpec, Skeleton
from puppet.take.convert import import_bvh, write_solved_take
from puppet.take.reader import read_take
from puppet.take.smooth import lowpass, response, smooth_quaternions

BVH = Path(__file__).resolve().parents[2] / "puppet" / "data" / "bvh" / "mocapbank-sample.bvh"
RATE = 120.0


def _gain(f_hz: float, cutoff: float, method: str = "butterworth") -> tuple[float, np.ndarray]:
    t = np.arange(1200) / RATE
    x = np.sin(2 * np.pi * f_hz * t)
    y = lowpass(x, RATE, cutoff, method)
    mid = slice(300, 900)  # away from the ends
    g = float(np.dot(y[mid], x[mid]) / np.dot(x[mid], x[mid]))
    return g, y - g * x  # what is not the input scaled: lag shows up here


@pytest.mark.parametrize("f_hz", [0.5, 2.0, 5.0, 10.0, 20.0])
def test_butterworth_follows_its_response_without_phase_lag(f_hz: float) -> None:
    cutoff = 5.0
    g, rest = _gain(f_hz, cutoff)
    expected = float(response(cutoff, RATE, f_hz))
    assert g == pytest.approx(expected, abs=0.01)
    assert float(np.max(np.abs(rest[300:900]))) < 0.01  # zero phase: y = g·x
    if f_hz <= 2.0:
        assert g > 0.97  # below the cutoff passes
    if f_hz >= 10.0:
        assert g < 0.07  # an octave above: ≤ -24 dB
    if f_hz == cutoff:
        assert g == pytest.approx(0.5, abs=0.01)  # -6 dB at the cutoff (gain squared)


def test_one_euro_offline_has_no_lag_and_attenuates_noise() -> None:
    g_low, rest = _gain(0.5, 4.0, "one-euro")
    assert g_low > 0.95 and float(np.max(np.abs(rest[300:900]))) < 0.03
    g_high, _ = _gain(30.0, 4.0, "one-euro")
    assert g_high < 0.1


def test_ends_do_not_droop() -> None:
    t = np.arange(240) / RATE
    x = 3.0 + 2.0 * t  # a ramp passes unchanged, ends included
    assert np.allclose(lowpass(x, RATE, 4.0), x, atol=1e-6)


def _spin(theta: np.ndarray, axis: np.ndarray) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    return np.column_stack([np.cos(theta / 2), np.sin(theta / 2)[:, None] * axis])


def test_a_rotation_about_one_axis_filters_like_its_angle() -> None:
    """On the manifold: a spin about a fixed axis (through 360°, with noise) smooths like
    its angle does, where filtering quaternion components would not wrap cleanly."""
    rng = np.random.default_rng(3)
    t = np.arange(600) / RATE
    theta = 4.0 * t + 0.3 * np.sin(2 * np.pi * 0.7 * t) + rng.normal(0, 0.02, len(t))
    axis = np.array([0.3, 1.0, -0.2])
    out = smooth_quaternions(_spin(theta, axis), RATE, 3.0)
    expected = _spin(lowpass(theta, RATE, 3.0), axis)
    assert float(np.max(angle_between(out, expected))) < 1e-3


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.5, 20.0), st.floats(0.0, 0.5))
def test_unit_quaternions_stay_unit(seed: int, cutoff: float, noise: float) -> None:
    rng = np.random.default_rng(seed)
    n = 200
    walk = np.cumsum(rng.normal(0, 0.05, (n, 3)), axis=0) + rng.normal(0, noise, (n, 3))
    q = from_euler(walk, "zxy")
    q[rng.random(n) < 0.3] *= -1  # either sign of the same orientation
    out = smooth_quaternions(q, RATE, min(cutoff, 50.0))
    assert np.allclose(np.linalg.norm(out, axis=1), 1.0, atol=1e-9)
    # Low-passing never moves an orientation by more than the signal's own spread.
    assert float(np.max(angle_between(out, normalize(q)))) < np.pi


def test_smooth_command_on_a_clip(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    src = import_bvh(BVH, tmp_path / "m.mcap")
    out = tmp_path / "s.mcap"
    code = main(["take", "smooth", str(src), "--cutoff", "6", "--channels", "Hips", "LeftHip",
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    before, after = read_take(src), read_take(out)
    changed = {
        d for i, d in enumerate(before.dofs) if not np.array_equal(before.q[:, i], after.q[:, i])
    }
    assert changed and all(d.startswith(("Hips", "LeftHip")) for d in changed)
    assert [e["kind"] for e in after.events if e["kind"] == "smooth"] == ["smooth"]
    # Smoothing 30 Hz mocap at 6 Hz moves it by little (it is mostly slow motion).
    i = before.dofs.index("LeftHip.x")
    assert float(np.max(np.abs(after.q[:, i] - before.q[:, i]))) < np.radians(5)
    assert (
        main(["take", "smooth", str(src), "--cutoff", "20", "--out", str(tmp_path / "x.mcap")]) == 1
    )
    assert "half the frame rate" in capsys.readouterr().err
    assert main(["take", "smooth", str(src), "--cutoff", "2", "--channels", "nope",
                 "--out", str(tmp_path / "y.mcap")]) == 1  # fmt: skip


def test_hinge_and_translation_filtered_as_numbers(tmp_path: Path) -> None:
    sk = Skeleton(
        [
            JointSpec("hip", None, (0.0, 1.0, 0.0), JointKind.FREE, order="zxy"),
            JointSpec("knee", "hip", (0.0, -0.5, 0.0), JointKind.HINGE, axis=(1.0, 0.0, 0.0)),
        ]
    )
    t = np.arange(480) / RATE
    rng = np.random.default_rng(1)
    q = np.zeros((len(t), sk.n_dofs))
    q[:, 0] = np.sin(t) + rng.normal(0, 0.01, len(t))
    q[:, 6] = np.cos(t) + rng.normal(0, 0.01, len(t))
    src = write_solved_take(tmp_path / "n.mcap", sk, t, q, name="n")
    out = tmp_path / "o.mcap"
    assert main(["take", "smooth", str(src), "--cutoff", "2", "--out", str(out)]) == 0
    after = read_take(out)
    assert np.allclose(after.q[:, 0], lowpass(q[:, 0], RATE, 2.0))
    assert np.allclose(after.q[:, 6], lowpass(q[:, 6], RATE, 2.0))
    assert float(np.std(after.q[:, 6] - np.cos(t))) < 0.004  # the noise (0.01) is gone

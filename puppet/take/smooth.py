"""Noise: zero-phase low-pass filtering of a take's joints.

Butterworth: a 2nd-order low-pass biquad (bilinear transform, cutoff
pre-warped) run forward and then backward over the frames, so the phase
shifts cancel: no lag, and the magnitude response is the biquad's squared,
``1 / (1 + (f/fc)^4)`` (-6 dB at the cutoff, -24 dB per octave above it).
The ends are padded with an odd reflection and the filter starts in its
steady state, so a take's first and last frames do not droop.

One Euro (Casiez et al. 2012): the adaptive filter the live bindings offer,
run offline forward then backward the same way: ``--cutoff`` is its minimum
cutoff, ``beta`` how fast the cutoff rises with speed.

Translations and hinge angles are filtered as numbers. A ball (or free)
joint's orientation is filtered on the quaternion manifold: first the
hemisphere-aligned quaternions as 4-vectors, normalised (a smooth running
reference ``r``); then the small rotations ``log(r⁻¹ q)`` of each frame from
that reference, mapped back with ``r exp(·)``. Outputs are unit quaternions,
and the Euler angles come back continuous with the recorded ones.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import numpy.typing as npt

from puppet.anim import qcurve
from puppet.anim.quat import from_euler, hemisphere_continuous, normalize, to_euler
from puppet.errors import TakeError
from puppet.rig.skeleton import DofKind, JointKind
from puppet.take.fill import joint_dofs
from puppet.take.reader import Take

Array = npt.NDArray[np.float64]
METHODS = ("butterworth", "one-euro")


def butterworth(cutoff_hz: float, rate_hz: float) -> tuple[Array, Array]:
    """(b, a) of the 2nd-order Butterworth low-pass at ``cutoff_hz`` (a[0] = 1)."""
    if not 0 < cutoff_hz < rate_hz / 2:
        raise TakeError(
            f"--cutoff {cutoff_hz:g} Hz: must be below half the frame rate ({rate_hz / 2:g} Hz)"
        )
    k = math.tan(math.pi * cutoff_hz / rate_hz)
    norm = 1 / (1 + math.sqrt(2) * k + k * k)
    b0 = k * k * norm
    b = np.array([b0, 2 * b0, b0])
    a = np.array([1.0, 2 * (k * k - 1) * norm, (1 - math.sqrt(2) * k + k * k) * norm])
    return b, a


def response(cutoff_hz: float, rate_hz: float, f_hz: npt.ArrayLike) -> Array:
    """Gain of :func:`filtfilt` with :func:`butterworth` at frequencies ``f_hz``."""
    b, a = butterworth(cutoff_hz, rate_hz)
    z = np.exp(-2j * np.pi * np.asarray(f_hz, dtype=float) / rate_hz)
    h = (b[0] + b[1] * z + b[2] * z * z) / (a[0] + a[1] * z + a[2] * z * z)
    return np.asarray(np.abs(h) ** 2)


def _biquad(b: Array, a: Array, x: Array) -> Array:
    """One pass along axis 0 (direct form II transposed), started in steady state."""
    y = np.empty_like(x)
    z1 = (b[1] - a[1] + b[2] - a[2]) * x[0]
    z2 = (b[2] - a[2]) * x[0]
    b0, b1, b2, a1, a2 = b[0], b[1], b[2], a[1], a[2]
    for i in range(len(x)):
        xi = x[i]
        yi = b0 * xi + z1
        z1 = b1 * xi - a1 * yi + z2
        z2 = b2 * xi - a2 * yi
        y[i] = yi
    return y


def _pad(x: Array, n: int) -> Array:
    """Odd reflection about each end (keeps value and slope there)."""
    n = min(n, len(x) - 1)
    if n <= 0:
        return x
    head = 2 * x[0] - x[n:0:-1]
    tail = 2 * x[-1] - x[-2 : -n - 2 : -1]
    return np.concatenate([head, x, tail])


def filtfilt(b: Array, a: Array, x: npt.ArrayLike, pad: int) -> Array:
    """Forward-backward filtering along axis 0: zero phase, the gain squared."""
    xa = np.asarray(x, dtype=float)
    if len(xa) < 2:
        return xa.copy()
    n = min(pad, len(xa) - 1)
    y = _pad(xa, n)
    y = _biquad(b, a, y)
    y = _biquad(b, a, y[::-1])[::-1]
    return np.asarray(y[n : n + len(xa)])


def one_euro(x: npt.ArrayLike, rate_hz: float, min_cutoff: float, beta: float) -> Array:
    """The One Euro filter along axis 0 (one direction), d_cutoff 1 Hz."""
    xa = np.asarray(x, dtype=float)
    if len(xa) < 2:
        return xa.copy()
    dt = 1.0 / rate_hz

    def alpha(cutoff: Array | float) -> Array:
        tau = 1.0 / (2 * np.pi * np.asarray(cutoff))
        return np.asarray(1.0 / (1.0 + tau / dt))

    y = np.empty_like(xa)
    y[0] = xa[0]
    dx = np.zeros_like(xa[0])
    a_d = alpha(1.0)
    for i in range(1, len(xa)):
        raw_dx = (xa[i] - y[i - 1]) / dt
        dx = dx + a_d * (raw_dx - dx)
        a = alpha(min_cutoff + beta * np.abs(dx))
        y[i] = y[i - 1] + a * (xa[i] - y[i - 1])
    return y


def lowpass(
    x: npt.ArrayLike,
    rate_hz: float,
    cutoff_hz: float,
    method: str = "butterworth",
    beta: float = 0.0,
    pad: int | None = None,
) -> Array:
    """Zero-phase low-pass of ``x`` along axis 0 by ``method``.

    ``pad``: frames of odd reflection at each end (Butterworth); by default
    about two cutoff periods, which lets the start-up transient die out.
    """
    if method == "butterworth":
        b, a = butterworth(cutoff_hz, rate_hz)
        n = max(6, int(2 * rate_hz / cutoff_hz)) if pad is None else pad
        return filtfilt(b, a, x, pad=n)
    if method == "one-euro":
        if not 0 < cutoff_hz < rate_hz / 2:
            raise TakeError(f"--cutoff {cutoff_hz:g} Hz: must be below {rate_hz / 2:g} Hz")
        fwd = one_euro(x, rate_hz, cutoff_hz, beta)
        return np.asarray(one_euro(fwd[::-1], rate_hz, cutoff_hz, beta)[::-1])
    raise TakeError(f"--method {method}: use {' or '.join(METHODS)}")


def _pad_rotations(q: Array, n: int) -> Array:
    """Odd reflection on the manifold: the frame k before the start is ``q0 exp(-log(q0⁻¹ q_k))``."""
    n = min(n, len(q) - 1)
    if n <= 0:
        return q

    def mirror(end: Array, others: Array) -> Array:
        return qcurve.mul(end, qcurve.conj(qcurve.mul(qcurve.conj(end), others)))

    head = mirror(q[0], q[n:0:-1])
    tail = mirror(q[-1], q[-2 : -n - 2 : -1])
    return hemisphere_continuous(np.concatenate([head, q, tail]))


def smooth_quaternions(
    q: npt.ArrayLike,
    rate_hz: float,
    cutoff_hz: float,
    method: str = "butterworth",
    beta: float = 0.0,
) -> Array:
    """Unit quaternions ``(n, 4)`` low-passed on the manifold (see the module doc).

    The reference is a low-pass at a quarter of the cutoff, which the filter
    then passes unchanged, so the result is the residual's low-pass on top of
    it (exactly the angle's low-pass for a rotation about one axis).
    """
    qs = hemisphere_continuous(normalize(q))
    n = min(max(6, int(2 * rate_hz / cutoff_hz)), len(qs) - 1)
    padded = _pad_rotations(qs, n)
    ref = normalize(lowpass(padded, rate_hz, cutoff_hz / 4, method, beta, pad=0))
    delta = qcurve.log(qcurve.mul(qcurve.conj(ref), padded))
    smooth = lowpass(delta, rate_hz, cutoff_hz, method, beta, pad=0)
    out = normalize(qcurve.mul(ref, qcurve.exp(smooth)))
    return np.asarray(out[n : n + len(qs)])


def smooth_take(
    take: Take,
    cutoff_hz: float,
    method: str = "butterworth",
    channels: list[str] | None = None,
    beta: float = 0.0,
) -> tuple[Array, list[str]]:
    """The take's joints low-passed (a copy), and the joints that were."""
    if method not in METHODS:
        raise TakeError(f"--method {method}: use {' or '.join(METHODS)}")
    if len(take.times) < 2:
        raise TakeError(f"{take.path}: fewer than two frames to smooth")
    if not np.all(np.isfinite(take.q)):
        raise TakeError(f"{take.path}: has missing (NaN) values: `puppet take fill` it first")
    skeleton = take.skeleton()
    cols = joint_dofs(skeleton, take.dofs)
    rate = take.rate_hz()
    wanted: set[str] | None = None
    lone: set[str] = set()
    if channels:
        wanted = set()
        for name in channels:
            if name in cols:
                wanted.add(name)
            elif name in take.dofs:
                lone.add(name)
            else:
                raise TakeError(
                    f"--channels {name}: no such joint or dof in the take (joints: {', '.join(cols)})"
                )
    out = np.array(take.q, dtype=float)
    done: list[str] = []
    for joint, c in cols.items():
        names = [take.dofs[i] for i in c]
        if wanted is not None and joint not in wanted:
            c = [i for i, n in zip(c, names) if n in lone]
            names = [take.dofs[i] for i in c]
            if not c:
                continue
        spec = skeleton.joints[skeleton.index[joint]]
        kinds = [skeleton.dof_kind[skeleton.dof_index[n]] for n in names]
        ball = spec.kind in (JointKind.BALL, JointKind.FREE)
        rot = [i for i, k in zip(c, kinds) if k == DofKind.ROTATION]
        lin = [i for i in c if i not in rot]
        own = [d for d, k, _ in spec.dofs() if k == DofKind.ROTATION]
        if ball and len(rot) == 3 and [take.dofs[i] for i in rot] == own:
            e = take.q[:, rot]
            sq = smooth_quaternions(from_euler(e, spec.order), rate, cutoff_hz, method, beta)
            out[:, rot] = to_euler(sq, spec.order, e)
        else:
            lin += rot  # a hinge (or a lone Euler dof): its angle as a number
        if lin:
            x = take.q[:, lin]
            rot_cols = [k for k, i in enumerate(lin) if i in rot]
            x[:, rot_cols] = np.unwrap(x[:, rot_cols], axis=0)
            # Filter the unwrapped angles, then give back the recorded whole turns.
            out[:, lin] = lowpass(x, rate, cutoff_hz, method, beta) + (take.q[:, lin] - x)
        done.append(joint)
    return out, done


def smooth_file(
    source: Path,
    out: Path,
    cutoff_hz: float,
    method: str = "butterworth",
    channels: list[str] | None = None,
    beta: float = 0.0,
) -> str:
    """``puppet take smooth``: writes ``out``; returns the line to print."""
    from puppet.take.reader import read_take
    from puppet.take.rewrite import rewrite_solved

    take = read_take(source)
    q, done = smooth_take(take, cutoff_hz, method, channels, beta)
    extra = {"smoothed": {"cutoff_hz": cutoff_hz, "method": method, "joints": done}}
    event = {"cutoff_hz": cutoff_hz, "method": method, "joints": done}
    path = rewrite_solved(take, q, out, events=[(take.start, "smooth", event)], extra=extra)
    rate = take.rate_hz()
    return f"{path}: {len(done)} joints low-passed at {cutoff_hz:g} Hz ({method}, {rate:.4g} Hz frames)"

"""Pose → vertex arrays for the preview: bones, joints, ground grid, axes, targets.

Pure numpy, no GL: every function returns float32 arrays a renderer uploads as
they are. Line arrays are ``(n_vertices, 6)``: xyz then rgb, two vertices per
segment. Triangle arrays are ``(n_vertices, 9)``: xyz, normal, rgb.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Color = tuple[float, float, float]

BONE_COLOR: Color = (0.95, 0.85, 0.35)
GRID_COLOR: Color = (0.35, 0.37, 0.40)
GRID_MAJOR_COLOR: Color = (0.50, 0.52, 0.55)
TARGET_COLOR: Color = (0.20, 0.95, 0.40)
GOAL_COLOR: Color = (0.95, 0.30, 0.80)


def bone_segments(parents: np.ndarray) -> np.ndarray:
    """(n_bones, 2) pairs ``(parent, child)`` of joint indices: one per non-root joint."""
    child = np.flatnonzero(parents >= 0)
    return np.stack([parents[child], child], axis=1).astype(np.intp)


def _lines(a: np.ndarray, b: np.ndarray, color: np.ndarray) -> np.ndarray:
    """Interleave segment ends ``a[i] → b[i]`` with per-segment colours."""
    n = len(a)
    out = np.empty((2 * n, 6), dtype=np.float32)
    out[0::2, :3] = a
    out[1::2, :3] = b
    out[0::2, 3:] = color
    out[1::2, 3:] = color
    return out


def bone_lines(world: np.ndarray, parents: np.ndarray, color: Color = BONE_COLOR) -> np.ndarray:
    """One line per bone from the parent joint's world position to the child's."""
    seg = bone_segments(parents)
    pos = world[:, :3, 3]
    return _lines(pos[seg[:, 0]], pos[seg[:, 1]], np.asarray(color, dtype=np.float32))


# An octahedral bone: a square ring at 10 % of the length, apexes at both ends.
_OCTA_RING = 0.1
_OCTA_FACES = np.array(
    [[0, 2, 3], [0, 3, 4], [0, 4, 5], [0, 5, 2], [1, 3, 2], [1, 4, 3], [1, 5, 4], [1, 2, 5]],
    dtype=np.intp,
)


def _perpendicular(d: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each row of ``d`` (unit rows)."""
    helper = np.where(np.abs(d[:, 1:2]) < 0.9, [[0.0, 1.0, 0.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(d, helper)
    return np.asarray(u / np.linalg.norm(u, axis=1, keepdims=True))


def bone_octahedra(
    world: np.ndarray, parents: np.ndarray, color: Color = BONE_COLOR, width: float = 0.12
) -> np.ndarray:
    """Solid octahedral bones (8 flat-shaded triangles each), the classic bones preview.

    Zero-length bones are skipped. ``width`` is the ring's half-size relative to
    the bone's length.
    """
    seg = bone_segments(parents)
    pos = world[:, :3, 3].astype(float)
    a = pos[seg[:, 0]]
    b = pos[seg[:, 1]]
    d = b - a
    length = np.linalg.norm(d, axis=1)
    keep = length > 1e-9
    a, b, d, length = a[keep], b[keep], d[keep], length[keep]
    n = len(a)
    if n == 0:
        return np.zeros((0, 9), dtype=np.float32)
    dn = d / length[:, None]
    u = _perpendicular(dn)
    v = np.cross(dn, u)
    r = (width * length)[:, None]
    mid = a + d * _OCTA_RING
    verts = np.empty((n, 6, 3))
    verts[:, 0] = a
    verts[:, 1] = b
    verts[:, 2] = mid + u * r
    verts[:, 3] = mid + v * r
    verts[:, 4] = mid - u * r
    verts[:, 5] = mid - v * r
    tri = verts[:, _OCTA_FACES]  # (n, 8, 3, 3)
    normal = np.cross(tri[:, :, 1] - tri[:, :, 0], tri[:, :, 2] - tri[:, :, 0])
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    out = np.empty((n, 8, 3, 9), dtype=np.float32)
    out[..., :3] = tri
    out[..., 3:6] = normal[:, :, None, :]
    out[..., 6:] = color
    return out.reshape(-1, 9)


def grid_lines(half_size: float = 2.0, step: float = 0.25, major_every: int = 4) -> np.ndarray:
    """A square ground grid on y = 0 centred on the origin; every ``major_every`` line brighter."""
    if step <= 0 or half_size <= 0:
        raise ValueError("grid step and size must be positive")
    n = round(half_size / step)
    ticks = np.arange(-n, n + 1)
    coord = ticks * step
    extent = n * step
    zeros = np.zeros_like(coord)
    full = np.full_like(coord, extent)
    # Lines parallel to Z (constant x), then parallel to X (constant z).
    a = np.concatenate([np.stack([coord, zeros, -full], 1), np.stack([-full, zeros, coord], 1)])
    b = np.concatenate([np.stack([coord, zeros, full], 1), np.stack([full, zeros, coord], 1)])
    major = np.concatenate([ticks, ticks]) % major_every == 0
    color = np.where(major[:, None], [GRID_MAJOR_COLOR], [GRID_COLOR]).astype(np.float32)
    return _lines(a, b, color)


def axes_lines(length: float = 0.5, origin: Sequence[float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """X red, Y green, Z blue from ``origin``."""
    o = np.asarray(origin, dtype=float)
    a = np.tile(o, (3, 1))
    b = a + np.eye(3) * length
    return _lines(a, b, np.eye(3, dtype=np.float32))


def joint_axes(world: np.ndarray, length: float = 0.05) -> np.ndarray:
    """Each joint's local frame as three short RGB lines (for debugging limits and axes)."""
    pos = world[:, :3, 3]
    n = len(pos)
    a = np.repeat(pos, 3, axis=0)
    b = a + (world[:, :3, :3].transpose(0, 2, 1) * length).reshape(n * 3, 3)
    color = np.tile(np.eye(3, dtype=np.float32), (n, 1))
    return _lines(a, b, color)


def cross_markers(
    points: np.ndarray, size: float = 0.04, color: Color = TARGET_COLOR
) -> np.ndarray:
    """A 3-axis cross at each point (IK targets, goals): 3 lines per point."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    n = len(p)
    offs = np.eye(3) * size
    a = (p[:, None, :] - offs[None]).reshape(n * 3, 3)
    b = (p[:, None, :] + offs[None]).reshape(n * 3, 3)
    return _lines(a, b, np.asarray(color, dtype=np.float32))


def targets_from_values(coordinates: Sequence[str], values: np.ndarray) -> dict[str, np.ndarray]:
    """Group IK coordinates ``ik.<goal>.x|y|z`` with their values into goal positions.

    Coordinates of a goal that are not bound stay 0. Names that are not IK
    coordinates are ignored.
    """
    goals: dict[str, np.ndarray] = {}
    for name, value in zip(coordinates, values):
        parts = name.split(".")
        if len(parts) != 3 or parts[0] != "ik" or parts[2] not in ("x", "y", "z"):
            continue
        goal = goals.setdefault(parts[1], np.zeros(3))
        goal["xyz".index(parts[2])] = float(value)
    return goals

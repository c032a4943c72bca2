"""Cameras: a level cinematic camera, mouse orbit/pan/zoom, paths, and the light's-eye view.

Conventions: Y up, metres; matrices are row-major numpy acting on column
vectors (``p' = M @ p``); upload them transposed to GL. A camera's orientation
is ``Ry(yaw) · Rx(tilt) · Rz(roll)`` applied to the GL view direction −Z, so
yaw 0 / tilt 0 looks down −Z (at a character that faces +Z), positive tilt
looks up, and roll is 0 — level — unless asked for.

The moves follow the terminology of camera motion: dolly along the line of sight, track horizontally across it, crane
vertically, tilt about the horizontal axis, pan about the vertical axis, zoom
changes the field of view, focus sets the focal distance; the aperture sets
how quickly things blur away from it (depth of field, :mod:`puppet.view.dof`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from puppet.anim.rigid import RotationInterp, keyed_rotation
from puppet.view.interp import Track

UP = np.array([0.0, 1.0, 0.0])
# Tilt stays short of straight up/down so the level frame never degenerates.
TILT_LIMIT = math.radians(89.0)


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def perspective(fov_y_deg: float, aspect: float, near: float, far: float) -> np.ndarray:
    """The GL perspective projection (clip z in [-1, 1])."""
    f = 1.0 / math.tan(math.radians(fov_y_deg) / 2.0)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[2, 2] = (far + near) / (near - far)
    m[2, 3] = 2.0 * far * near / (near - far)
    m[3, 2] = -1.0
    return m


def yaw_tilt_towards(direction: np.ndarray) -> tuple[float, float]:
    """The level camera's (yaw, tilt) that looks along ``direction``."""
    d = np.asarray(direction, dtype=float)
    n = float(np.linalg.norm(d))
    if n < 1e-12:
        return 0.0, 0.0
    d = d / n
    tilt = math.asin(max(-1.0, min(1.0, float(d[1]))))
    yaw = math.atan2(-float(d[0]), -float(d[2]))
    return yaw, tilt


@dataclass
class Camera:
    """A physical camera: where it stands, where it points, its lens and focus."""

    position: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.2, 3.5]))
    yaw: float = 0.0  # radians about world Y
    tilt: float = 0.0  # radians about the camera's horizontal axis
    roll: float = 0.0  # radians about the line of sight; 0 = level
    fov_y: float = 40.0  # degrees, vertical
    focus_distance: float = 3.5  # metres
    near: float = 0.05
    far: float = 100.0
    aperture: float = 0.0  # lens aperture diameter (m): 0 = a pinhole, all in focus
    # camera-to-world orientation keyed directly (a path's rotation keys); None: yaw/tilt/roll
    matrix: np.ndarray | None = None

    @classmethod
    def looking_at(
        cls, eye: np.ndarray, target: np.ndarray, fov_y: float = 40.0, roll: float = 0.0
    ) -> Camera:
        eye = np.asarray(eye, dtype=float)
        target = np.asarray(target, dtype=float)
        yaw, tilt = yaw_tilt_towards(target - eye)
        dist = float(np.linalg.norm(target - eye))
        return cls(eye.copy(), yaw, tilt, roll, fov_y, focus_distance=max(dist, 1e-3))

    def copy(self) -> Camera:
        m = None if self.matrix is None else self.matrix.copy()
        return replace(self, position=self.position.copy(), matrix=m)

    # --- frame -----------------------------------------------------------------------
    def rotation(self) -> np.ndarray:
        """Camera-to-world rotation (columns: right, up, back)."""
        if self.matrix is not None:
            return np.asarray(self.matrix)
        return np.asarray(_rot_y(self.yaw) @ _rot_x(self.tilt) @ _rot_z(self.roll))

    @property
    def forward(self) -> np.ndarray:
        return -self.rotation()[:, 2]

    @property
    def right(self) -> np.ndarray:
        return self.rotation()[:, 0]

    @property
    def up(self) -> np.ndarray:
        return self.rotation()[:, 1]

    def view_matrix(self) -> np.ndarray:
        r = self.rotation()
        # a keyed matrix need not be a rotation (matrix interpolation): invert it honestly
        inv = r.T if self.matrix is None else np.linalg.inv(r)
        m = np.eye(4)
        m[:3, :3] = inv
        m[:3, 3] = -inv @ self.position
        return m

    def projection_matrix(self, aspect: float) -> np.ndarray:
        return perspective(self.fov_y, aspect, self.near, self.far)

    def view_projection(self, aspect: float) -> np.ndarray:
        return np.asarray(self.projection_matrix(aspect) @ self.view_matrix())

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """World points → pixel coordinates ``(x, y_from_top, ndc_depth)``; NaN behind the camera."""
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        h = np.concatenate([p, np.ones((len(p), 1))], axis=1)
        clip = h @ self.view_projection(width / height).T
        w = clip[:, 3:4]
        with np.errstate(divide="ignore", invalid="ignore"):
            ndc = np.where(w > 1e-9, clip[:, :3] / w, np.nan)
        x = (ndc[:, 0] + 1.0) * 0.5 * width
        y = (1.0 - ndc[:, 1]) * 0.5 * height
        return np.stack([x, y, ndc[:, 2]], axis=1)

    # --- the cinematic moves -------------------------------------------------------------
    def dolly(self, metres: float) -> None:
        """Move along the line of sight (towards what it looks at); focus follows."""
        self.position = self.position + self.forward * metres
        self.focus_distance = max(1e-3, self.focus_distance - metres)

    def track(self, metres: float) -> None:
        """Move horizontally, perpendicular to the line of sight (positive = to the right)."""
        right = np.array([math.cos(self.yaw), 0.0, -math.sin(self.yaw)])
        self.position = self.position + right * metres

    def crane(self, metres: float) -> None:
        """Raise (or lower) the camera vertically."""
        self.position = self.position + UP * metres

    def tilt_by(self, radians: float) -> None:
        """Rotate about the horizontal axis across the line of sight (positive = up)."""
        self.tilt = max(-TILT_LIMIT, min(TILT_LIMIT, self.tilt + radians))

    def pan(self, radians: float) -> None:
        """Rotate about the vertical axis (positive = to the left)."""
        self.yaw = self.yaw + radians

    def zoom(self, fov_y: float) -> None:
        """Change the lens's vertical field of view (degrees)."""
        self.fov_y = max(1.0, min(150.0, fov_y))

    def focus(self, metres: float) -> None:
        self.focus_distance = max(1e-3, metres)

    def level(self) -> None:
        self.roll = 0.0


@dataclass
class OrbitCamera:
    """The interactive camera: orbit a target, pan it, zoom by dollying in and out."""

    target: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    distance: float = 3.5
    yaw: float = 0.0
    tilt: float = -0.15
    fov_y: float = 40.0
    min_distance: float = 0.2
    max_distance: float = 50.0

    def camera(self) -> Camera:
        rot = _rot_y(self.yaw) @ _rot_x(self.tilt)
        eye = self.target + rot[:, 2] * self.distance
        return Camera(eye, self.yaw, self.tilt, 0.0, self.fov_y, self.distance)

    def orbit(self, dx_px: float, dy_px: float, sensitivity: float = 0.005) -> None:
        """Drag: yaw around the target, tilt over it."""
        self.yaw -= dx_px * sensitivity
        self.tilt = max(-TILT_LIMIT, min(TILT_LIMIT, self.tilt - dy_px * sensitivity))

    def pan(self, dx_px: float, dy_px: float, viewport_height: int) -> None:
        """Drag: move the target in the view plane so the grabbed point follows the mouse."""
        cam = self.camera()
        metres_per_px = (
            2.0 * self.distance * math.tan(math.radians(self.fov_y) / 2) / viewport_height
        )
        self.target = self.target + (-cam.right * dx_px + cam.up * dy_px) * metres_per_px

    def zoom(self, steps: float) -> None:
        """Scroll: dolly towards the target (a dolly, not a lens zoom: perspective stays)."""
        self.distance = max(self.min_distance, min(self.max_distance, self.distance * 0.9**steps))

    def framing(self, points: np.ndarray, aspect: float, pad: float = 0.15) -> OrbitCamera:
        """The same view direction and lens, aimed and dollied so ``points`` fill the frame.

        The box around the points grows by ``pad`` of its size (and 10 cm: the mesh
        reaches past the joints); its bounding sphere then fits the narrower of the
        two fields of view.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        p = p[np.isfinite(p).all(axis=1)]
        if len(p) == 0:
            return replace(self, target=self.target.copy())
        lo, hi = p.min(axis=0), p.max(axis=0)
        grow = (hi - lo) * pad + 0.1
        lo, hi = lo - grow, hi + grow
        radius = float(np.linalg.norm(hi - lo)) / 2.0
        half_y = math.radians(self.fov_y) / 2.0
        half = min(half_y, math.atan(math.tan(half_y) * aspect))
        distance = max(self.min_distance, radius / math.sin(half))
        return replace(self, target=(lo + hi) / 2.0, distance=distance,
                       max_distance=max(self.max_distance, distance))  # fmt: skip


@dataclass
class Light:
    """A spotlight: position, aim and cone; its camera is the light's-eye view."""

    position: np.ndarray = field(default_factory=lambda: np.array([2.0, 4.0, 3.0]))
    target: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    cone_deg: float = 50.0

    def eye_view(self) -> Camera:
        return Camera.looking_at(self.position, self.target, fov_y=self.cone_deg)


@dataclass
class CameraPath:
    """A camera on a motion path, oriented by a look-at path: level unless rolled.

    Each track is keyed on its own times. The look-at point is the ``look_at``
    track, or — when a subject position is passed to :meth:`camera` (a joint
    the camera follows) — the subject plus the ``look_at`` track as an offset.
    ``focus`` absent means the focus is pulled to the look-at distance.
    ``cuts`` are times where the shot changes instantly: no track interpolates
    across a cut. ``max_tilt`` (radians) bounds how far the camera may tilt.
    ``constant_speed`` moves the camera at constant speed along its path within
    each shot (arc-length reparameterisation of the motion path).
    ``rotation`` keys (times, (n, 3, 3) camera-to-world matrices) orient the
    camera directly instead of the look-at, between keys by ``rotation_interp``:
    ``quat`` (slerp) or ``matrix`` (entries lerped: not a rotation mid-way).
    ``aperture`` is the lens's (m), for depth of field.
    """

    position: Track
    look_at: Track | None = None
    fov: Track | None = None
    focus: Track | None = None
    roll: Track | None = None
    cuts: tuple[float, ...] = ()
    max_tilt: float = TILT_LIMIT
    constant_speed: bool = False
    rotation: tuple[np.ndarray, np.ndarray] | None = None
    rotation_interp: RotationInterp = "quat"
    aperture: float = 0.0

    def _rotation_at(self, t: float) -> np.ndarray | None:
        if self.rotation is None:
            return None
        times, mats = self.rotation
        lo, hi = Track(times, np.zeros((len(times), 1)))._shot(t, self.cuts)
        return keyed_rotation(times[lo:hi], mats[lo:hi], t, self.rotation_interp)

    def camera(self, t: float, subject: np.ndarray | None = None) -> Camera:
        if self.constant_speed:
            eye = self.position.at_constant_speed(t, self.cuts)
        else:
            eye = self.position.at(t, self.cuts)
        offset = self.look_at.at(t, self.cuts) if self.look_at is not None else np.zeros(3)
        target = offset if subject is None else np.asarray(subject, dtype=float) + offset
        yaw, tilt = yaw_tilt_towards(target - eye)
        tilt = max(-self.max_tilt, min(self.max_tilt, tilt))
        fov = float(self.fov.at(t, self.cuts)[0]) if self.fov else 40.0
        roll = float(self.roll.at(t, self.cuts)[0]) if self.roll else 0.0
        if self.focus is not None:
            focus = float(self.focus.at(t, self.cuts)[0])
        else:  # pull focus to the object of interest
            focus = float(np.linalg.norm(target - eye))
        cam = Camera(eye, yaw, tilt, roll, fov, max(focus, 1e-3), aperture=self.aperture)
        cam.matrix = self._rotation_at(t)
        return cam

    @property
    def duration(self) -> float:
        ends = [float(self.position.times[-1])]
        ends += [float(tr.times[-1]) for tr in (self.look_at, self.fov, self.focus) if tr]
        return max(ends)

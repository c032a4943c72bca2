"""The optional ``[view]`` config section: window, layers, camera, light and a camera path.

```toml
[view]
width = 1280
height = 720
hud_channels = ["waldo/3/position"]
[view.camera]            # the interactive orbit camera's start
target = [0.0, 1.0, 0.0]
distance = 3.5
yaw_deg = 20.0
[view.path]              # optional cinematic camera: motion path + look-at path
position = [[0.0, 0.0, 1.4, 4.0], [6.0, 3.0, 1.6, 2.0]]   # [t, x, y, z] keys
look_at = [[0.0, 0.0, 1.2, 0.0]]
follow = "head"          # look at this joint (look_at becomes an offset)
interpolation = "beta"   # smooth | linear | step | beta
beta = { bias = 1.0, tension = 0.0 }
[view.dof]               # depth of field: 0 aperture = everything sharp
aperture = 0.02          # lens aperture diameter (m)
```
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from puppet.anim.rigid import RotationInterp
from puppet.config.schema import Where, opt, parse, suggest
from puppet.rig.skeleton import Skeleton
from puppet.view.camera import TILT_LIMIT, Camera, CameraPath, Light, OrbitCamera
from puppet.view.interp import Track
from puppet.view.mesh import MESH_RESOLUTION, SOFTWARE_MESH_RESOLUTION

Vec3 = tuple[float, float, float]
Key4 = tuple[float, float, float, float]
Key1 = tuple[float, float]


@dataclass(frozen=True)
class OrbitOptions:
    target: Vec3 = (0.0, 1.0, 0.0)
    distance: float = opt(3.5, min=0.05, doc="metres from the target")
    yaw_deg: float = 20.0
    tilt_deg: float = opt(-8.0, min=-89.0, max=89.0)
    fov_deg: float = opt(40.0, min=1.0, max=150.0)


@dataclass(frozen=True)
class LightOptions:
    position: Vec3 = (2.0, 4.0, 3.0)
    target: Vec3 = (0.0, 1.0, 0.0)
    cone_deg: float = opt(50.0, min=1.0, max=170.0)


def _check_times(keys: Sequence[tuple[float, ...]], where: Where) -> None:
    times = [k[0] for k in keys]
    if any(b <= a for a, b in itertools.pairwise(times)):
        raise where.error("keys with strictly increasing times", times)


@dataclass(frozen=True)
class BetaOptions:
    """A Beta-spline's shape: bias β1 skews, tension β2 tightens (1, 0: a B-spline)."""

    bias: float = opt(1.0, min=1e-3, max=1e3, doc="β1")
    tension: float = opt(0.0, min=0.0, max=1e4, doc="β2")


@dataclass(frozen=True)
class DofOptions:
    aperture: float = opt(0.0, min=0.0, max=1.0, doc="lens aperture diameter (m); 0 = off")
    max_blur_px: float = opt(16.0, min=1.0, max=64.0, doc="largest circle of confusion")


@dataclass(frozen=True)
class PathOptions:
    position: tuple[Key4, ...] = opt(doc="motion path keys [t, x, y, z]")
    look_at: tuple[Key4, ...] = ()
    follow: str | None = None
    fov_deg: tuple[Key1, ...] = ()
    focus: tuple[Key1, ...] = ()
    roll_deg: tuple[Key1, ...] = ()
    cuts: tuple[float, ...] = ()
    max_tilt_deg: float = opt(89.0, min=0.0, max=89.0)
    constant_speed: bool = False
    interpolation: Literal["smooth", "linear", "step", "beta"] = "smooth"
    beta: BetaOptions = field(default_factory=BetaOptions)
    rotation: tuple[Key4, ...] = opt((), doc="orientation keys [t, yaw, tilt, roll] degrees")
    rotation_interp: RotationInterp = "quat"

    def check(self, where: Where) -> None:
        if not self.position:
            raise where.key("position").error("at least one key [t, x, y, z]", "an empty list")
        for name in ("position", "look_at", "fov_deg", "focus", "roll_deg", "rotation"):
            _check_times(getattr(self, name), where.key(name))
        if self.rotation and (self.look_at or self.follow or self.roll_deg):
            raise where.key("rotation").error(
                "rotation keys or a look-at (look_at, follow, roll_deg), not both", "both"
            )


@dataclass(frozen=True)
class ViewSection:
    width: int = opt(1280, min=64, max=8192)
    height: int = opt(720, min=64, max=8192)
    fps: float = opt(60.0, min=1.0, max=500.0, doc="window frame-rate cap")
    mesh: bool = True
    bones: bool = True
    grid: bool = True
    axes: bool = True
    targets: bool = True
    resolution: int | None = opt(
        None,
        min=1,
        max=32,
        doc=f"character mesh tessellation (default {MESH_RESOLUTION}; {SOFTWARE_MESH_RESOLUTION} "
        "in a live view on a software rasteriser, where drawing takes the CPU)",
    )
    hud: bool = True
    hud_channels: tuple[str, ...] = ()
    camera: OrbitOptions = field(default_factory=OrbitOptions)
    light: LightOptions = field(default_factory=LightOptions)
    path: PathOptions | None = None
    dof: DofOptions = field(default_factory=DofOptions)

    def orbit_camera(self) -> OrbitCamera:
        c = self.camera
        return OrbitCamera(
            np.array(c.target, dtype=float),
            c.distance,
            math.radians(c.yaw_deg),
            math.radians(c.tilt_deg),
            c.fov_deg,
        )

    def make_light(self) -> Light:
        lo = self.light
        return Light(np.array(lo.position), np.array(lo.target), lo.cone_deg)

    def camera_path(self, rotation_interp: RotationInterp | None = None) -> CameraPath | None:
        """The cinematic camera (``rotation_interp`` overrides the path's)."""
        p = self.path
        if p is None:
            return None
        kind = p.interpolation
        beta = (p.beta.bias, p.beta.tension)

        def vec(keys: Sequence[tuple[float, ...]]) -> Track | None:
            return Track.of([(k[0], k[1:]) for k in keys], kind, beta) if keys else None

        def scalar(keys: Sequence[Key1], scale: float = 1.0) -> Track | None:
            return Track.of([(k[0], k[1] * scale) for k in keys], kind, beta) if keys else None

        rotation = None
        if p.rotation:
            times = np.array([k[0] for k in p.rotation])
            mats = np.array([_orientation(*k[1:]) for k in p.rotation])
            rotation = (times, mats)

        position = vec(p.position)
        assert position is not None  # check() guarantees a key
        look_at = vec(p.look_at)
        if look_at is None and p.follow is None:
            look_at = Track.of([(0.0, self.camera.target)])
        return CameraPath(
            position=position,
            look_at=look_at,
            fov=scalar(p.fov_deg),
            focus=scalar(p.focus),
            roll=scalar(p.roll_deg, math.pi / 180.0),
            cuts=tuple(sorted(p.cuts)),
            max_tilt=min(math.radians(p.max_tilt_deg), TILT_LIMIT),
            constant_speed=p.constant_speed,
            rotation=rotation,
            rotation_interp=rotation_interp or p.rotation_interp,
            aperture=self.dof.aperture,
        )


def _orientation(yaw_deg: float, tilt_deg: float, roll_deg: float) -> np.ndarray:
    """The camera-to-world matrix of a level-convention (yaw, tilt, roll) in degrees."""
    r = math.radians
    return Camera(yaw=r(yaw_deg), tilt=r(tilt_deg), roll=r(roll_deg)).rotation()


DEFAULT = ViewSection()


def parse_view_section(table: dict[str, Any], where: Where, skeleton: Skeleton) -> ViewSection:
    """Validate ``[view]``; a ``path.follow`` joint must exist in the rig."""
    section = parse(ViewSection, table, where)
    if section.path is not None and section.path.follow is not None:
        follow = section.path.follow
        if follow not in skeleton.index:
            raise (
                where.key("path")
                .key("follow")
                .error("a joint of the rig", follow, suggest(follow, skeleton.names))
            )
    return section

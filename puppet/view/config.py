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
```
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from puppet.config.schema import Where, opt, parse, suggest
from puppet.rig.skeleton import Skeleton
from puppet.view.camera import TILT_LIMIT, CameraPath, Light, OrbitCamera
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
    interpolation: Literal["smooth", "linear", "step"] = "smooth"

    def check(self, where: Where) -> None:
        if not self.position:
            raise where.key("position").error("at least one key [t, x, y, z]", "an empty list")
        for name in ("position", "look_at", "fov_deg", "focus", "roll_deg"):
            _check_times(getattr(self, name), where.key(name))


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

    def camera_path(self) -> CameraPath | None:
        p = self.path
        if p is None:
            return None
        kind = p.interpolation

        def vec(keys: Sequence[tuple[float, ...]]) -> Track | None:
            return Track.of([(k[0], k[1:]) for k in keys], kind) if keys else None

        def scalar(keys: Sequence[Key1], scale: float = 1.0) -> Track | None:
            return Track.of([(k[0], k[1] * scale) for k in keys], kind) if keys else None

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
        )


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

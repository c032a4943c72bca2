"""One viewer frame, independent of where it is shown: mailbox → scene → pixels + HUD.

The window app (``app.py``) and offscreen renders (benchmarks, tests) share it.
Reading the mailbox takes its lock for a pointer swap only, so drawing never
holds up the loop.
"""

from __future__ import annotations

import enum
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from puppet.deform.config import DeformSection
from puppet.deform.mesh import MeshDeformer
from puppet.rig.skeleton import Skeleton
from puppet.sink import Event, Mailbox, SinkContext, Tick
from puppet.view.camera import Camera
from puppet.view.config import DEFAULT, ViewSection
from puppet.view.geometry import targets_from_values
from puppet.view.hud import RecordState, hud_lines, rasterize
from puppet.view.mesh import character_mesh, live_mesh_resolution, rest_world
from puppet.view.renderer import Renderer, Scene

HUD_PERIOD_S = 0.1  # text is re-rasterised at 10 Hz; the 3D view every frame


class CameraMode(enum.Enum):
    ORBIT = "orbit"  # mouse orbit / pan / zoom
    RIG = "rig"  # the cinematic rig, operated from the keyboard
    PATH = "path"  # motion path + look-at path from [view.path]
    LIGHT = "light"  # the light's-eye view


def view_section(ctx: SinkContext | None) -> ViewSection:
    config = getattr(ctx, "config", None)
    sections = getattr(config, "sections", None) or {}
    section = sections.get("view")
    return section if isinstance(section, ViewSection) else DEFAULT


def character_section(ctx: SinkContext | None) -> Any:
    """The character a ``[rig] file`` read (puppet.character.Character), if any."""
    config = getattr(ctx, "config", None)
    sections = getattr(config, "sections", None) or {}
    return sections.get("character")


def deform_section(ctx: SinkContext | None) -> DeformSection | None:
    """The config's ``[[deform]]`` lattices, if any."""
    config = getattr(ctx, "config", None)
    sections = getattr(config, "sections", None) or {}
    section = sections.get("deform")
    return section if isinstance(section, DeformSection) else None


class Viewer:
    """Draws the latest tick with a chosen camera into any framebuffer."""

    def __init__(
        self,
        gl: Any,
        skeleton: Skeleton,
        section: ViewSection = DEFAULT,
        *,
        channel_names: Callable[[], Sequence[str]] = tuple,
        target_names: Sequence[str] = (),
        stats: Callable[[], Mapping[str, float]] | None = None,
        mesh_resolution: int | None = None,
        deform: DeformSection | None = None,
        character: Any = None,
    ) -> None:
        self.skeleton = skeleton
        self.section = section
        mesh = (
            character_mesh(
                skeleton, mesh_resolution or section.resolution or live_mesh_resolution(gl)
            )
            if character is None
            else None
        )
        self.renderer = Renderer(gl, skeleton, mesh)
        if character is not None:
            from puppet.view.character import CharacterDrawer

            self.renderer.character = CharacterDrawer(gl, character, skeleton)
        layers = self.renderer.layers
        layers.mesh, layers.bones, layers.grid = section.mesh, section.bones, section.grid
        layers.axes, layers.targets = section.axes, section.targets
        self.renderer.light = section.make_light()
        self.renderer.dof_max_blur_px = section.dof.max_blur_px
        self.orbit = section.orbit_camera()
        self.rig = self.orbit.camera()
        self.rig.aperture = section.dof.aperture  # depth of field: the cinematic cameras only
        self.path = section.camera_path()
        self.mode = CameraMode.PATH if self.path is not None else CameraMode.ORBIT
        self.path_start = time.perf_counter()
        self.channel_names = channel_names
        self.target_names = tuple(target_names)
        self.stats = stats
        self.record = RecordState()
        self.show_hud = section.hud
        self._rest = rest_world(skeleton)
        self._world_now = self._rest
        # Lattices deform the bind pose on the CPU when an amount changes; the GPU skins it.
        self.deformer: MeshDeformer | None = None
        if deform is not None and deform.lattices and mesh is not None:
            self.deformer = MeshDeformer(
                mesh.positions, mesh.normals, deform, self._rest, skeleton.index
            )
            self._deform_slots = self.deformer.slots(self.target_names)
            self._amounts = self.deformer.rest_amounts.copy()
        self.deform_times: deque[float] = deque(maxlen=120)
        self._hud: np.ndarray | None = None
        self._hud_at = 0.0
        self.frame_times: deque[float] = deque(maxlen=120)
        self._last_version = -1
        self._last_index = -1

    @classmethod
    def for_context(
        cls, gl: Any, ctx: SinkContext, stats: Callable[[], Mapping[str, float]] | None = None
    ) -> Viewer:
        return cls(
            gl,
            ctx.skeleton,
            view_section(ctx),
            channel_names=ctx.channel_names,
            target_names=ctx.target_names,
            stats=stats,
            deform=deform_section(ctx),
            character=character_section(ctx),
        )

    # --- state -----------------------------------------------------------------------
    def camera(self) -> Camera:
        if self.mode is CameraMode.PATH and self.path is not None:
            t = (time.perf_counter() - self.path_start) % max(self.path.duration, 1e-3)
            subject = None
            follow = self.section.path.follow if self.section.path else None
            if follow is not None:
                subject = self._world_now[self.skeleton.index[follow], :3, 3]
            return self.path.camera(t, subject)
        if self.mode is CameraMode.LIGHT:
            return self.renderer.light.eye_view()
        if self.mode is CameraMode.RIG:
            return self.rig
        return self.orbit.camera()

    def set_mode(self, mode: CameraMode) -> None:
        if mode is CameraMode.PATH and self.path is None:
            return
        if mode is CameraMode.RIG and self.mode is not CameraMode.RIG:
            aperture = self.rig.aperture
            self.rig = self.camera().copy()  # the rig starts from wherever we look now
            self.rig.aperture = aperture  # keeping its lens
        if mode is CameraMode.PATH:
            self.path_start = time.perf_counter()
        self.mode = mode

    def feed_events(self, events: Sequence[Event]) -> None:
        self.record.feed(events)

    def scene(self, tick: Tick | None) -> Scene:
        world = self._rest if tick is None else tick.world
        self._world_now = world
        targets = np.zeros((0, 3))
        effectors = np.zeros((0, 3))
        if tick is not None and self.target_names:
            goals = targets_from_values(self.target_names, tick.targets)
            if goals:
                targets = np.array(list(goals.values()))
                # A goal named after a joint is that joint's target: show the gap.
                if all(g in self.skeleton.index for g in goals):
                    effectors = np.array([world[self.skeleton.index[g], :3, 3] for g in goals])
        shapes: dict[str, float] = {}
        if tick is not None and self.renderer.character is not None:
            shapes = {
                name: float(tick.targets[k])
                for k, name in enumerate(self.target_names)
                if name.startswith(("shape.", "expr.")) and k < len(tick.targets)
            }
        return Scene(world, targets, effectors, shapes)

    def update_deform(self, targets: np.ndarray | None) -> bool:
        """Re-deform the bind pose when a lattice's amount changed; True when it did."""
        d = self.deformer
        if d is None:
            return False
        amounts = d.amounts(targets, self._deform_slots)
        if np.array_equal(amounts, self._amounts):
            return False
        t0 = time.perf_counter()
        positions, normals = d.apply(amounts)
        self.renderer.update_mesh(positions, normals)
        self._amounts = amounts
        self.deform_times.append(time.perf_counter() - t0)
        return True

    # --- drawing ---------------------------------------------------------------------
    def draw(self, mailbox: Mailbox | None, size: tuple[int, int], fbo: Any = None) -> None:
        t0 = time.perf_counter()
        tick = mailbox.get() if mailbox is not None else None
        if tick is not None and tick.index != self._last_index:
            self._last_index = tick.index
            if tick.events:
                self.record.feed(tick.events)
        self._world_now = self._rest if tick is None else tick.world
        self.update_deform(None if tick is None else tick.targets)
        scene = self.scene(tick)
        camera = self.camera()
        self.renderer.render(scene, camera, size, fbo)
        if self.show_hud:
            if self._hud is None or t0 - self._hud_at >= HUD_PERIOD_S:
                self._hud = rasterize(self._hud_text(tick, camera))
                self._hud_at = t0
            self.renderer.draw_overlay(self._hud, 8, 8, size)
        self.frame_times.append(time.perf_counter() - t0)

    def fps(self) -> float:
        if not self.frame_times:
            return 0.0
        return 1.0 / max(float(np.mean(self.frame_times)), 1e-6)

    def _hud_text(
        self, tick: Tick | None, camera: Camera
    ) -> list[tuple[str, tuple[int, int, int]]]:
        extra = [
            f"camera {self.mode.value}  fov {camera.fov_y:.0f} deg  focus {camera.focus_distance:.2f} m"
            + (f"  aperture {1000.0 * camera.aperture:.0f} mm" if camera.aperture > 0 else "")
            + f"  draw {1000.0 * float(np.mean(self.frame_times or [0.0])):.1f} ms",
        ]
        loop = self.stats() if self.stats is not None else None
        return hud_lines(
            tick, list(self.channel_names()), self.section.hud_channels, loop, self.record, extra
        )

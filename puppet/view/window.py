"""The viewer's window: glfw + moderngl on the main thread of the viewer's child process.

``window_loop`` runs in the child that ``proc.py`` spawns (the entry point is
``app.run_window``): it draws the latest tick the feeder shared until the
window closes. Mouse: left drag orbits, right/middle drag pans, the wheel
dollies in and out. Keys:

* ``1`` orbit · ``2`` cinematic rig · ``3`` camera path · ``4`` light's-eye view
* rig: ``W``/``S`` dolly, ``A``/``D`` track, ``R``/``F`` crane, arrows pan and
  tilt, ``Z``/``X`` zoom (field of view), ``,``/``.`` focus, ``[``/``]`` aperture
  (depth of field), ``L`` level
* ``M`` mesh · ``B`` bones · ``G`` grid · ``H`` HUD · ``J`` joint axes · ``Esc`` quit
"""

from __future__ import annotations

import math
import time
from typing import Any

from puppet.view.frames import WARM_UP_FRAMES, delivered_fps, frame_summary
from puppet.view.viewer import CameraMode, Viewer

RIG_SPEED = 1.0  # metres per second for dolly / track / crane keys
RIG_TURN = math.radians(45.0)  # radians per second for pan / tilt keys
APERTURE_SPEED = 0.02  # metres of lens aperture per second for the [ / ] keys


def _glfw() -> Any:
    import glfw

    if not glfw.init():
        raise RuntimeError("glfw could not initialise (no display?)")
    return glfw


def window_loop(source: Any, init: Any) -> dict[str, float]:
    """The child's main thread: a glfw window drawing ``source.mailbox`` (see ``proc``)."""
    import moderngl

    glfw = _glfw()
    section = init.section
    try:
        glfw.window_hint(glfw.CONTEXT_VERSION_MAJOR, 3)
        glfw.window_hint(glfw.CONTEXT_VERSION_MINOR, 3)
        glfw.window_hint(glfw.OPENGL_PROFILE, glfw.OPENGL_CORE_PROFILE)
        glfw.window_hint(glfw.OPENGL_FORWARD_COMPAT, True)
        width, height = init.size or (section.width, section.height)
        window = glfw.create_window(width, height, "puppet", None, None)
        if not window:
            raise RuntimeError("glfw could not open a window")
        glfw.make_context_current(window)
        glfw.swap_interval(1)
        gl = moderngl.create_context()
        viewer = Viewer(
            gl, init.skeleton, section, channel_names=lambda: source.names,
            target_names=init.target_names, stats=lambda: source.stats,
            mesh_resolution=init.mesh_resolution, deform=init.deform, character=init.character,
        )  # fmt: skip
        _Input(glfw, window, viewer).install()
        frame_budget = 1.0 / section.fps
        frames = 0
        times: list[float] = []
        starts: list[float] = []
        last = time.perf_counter()
        due = last
        while not glfw.window_should_close(window) and not source.closed:
            glfw.poll_events()
            now = time.perf_counter()
            _rig_keys(glfw, window, viewer, now - last)
            last = now
            source.drain()
            viewer.feed_events(source.take_events())
            fb_width, fb_height = glfw.get_framebuffer_size(window)
            if fb_width > 0 and fb_height > 0:
                viewer.draw(source.mailbox, (fb_width, fb_height), gl.screen)
                glfw.swap_buffers(window)
                source.frame_drawn()
            times.append(time.perf_counter() - now)
            starts.append(now)
            frames += 1
            if init.max_frames is not None and frames >= init.max_frames:
                break
            # Without vsync (Xvfb, some drivers) cap the rate instead of spinning. Frames
            # are due on a fixed grid, so a sleep that wakes late or a slow frame shortens
            # the next wait instead of lowering the rate; a whole frame behind, the grid
            # starts afresh (no burst of frames to catch up).
            due += frame_budget
            spare = due - time.perf_counter()
            if spare > 0:
                time.sleep(spare)
            elif spare < -frame_budget:
                due = time.perf_counter()
        closed = bool(glfw.window_should_close(window))
        viewer.renderer.release()
        glfw.destroy_window(window)
        summary = frame_summary(times[WARM_UP_FRAMES:])
        return {
            **summary,
            **delivered_fps(starts[WARM_UP_FRAMES:]),
            "frames": frames,
            "closed_by_user": float(closed),
        }
    finally:
        glfw.terminate()


class _Input:
    """Mouse orbit / pan / zoom and the toggle keys."""

    def __init__(self, glfw: Any, window: Any, viewer: Viewer) -> None:
        self.glfw, self.window, self.viewer = glfw, window, viewer
        self.last: tuple[float, float] | None = None

    def install(self) -> None:
        g = self.glfw
        g.set_cursor_pos_callback(self.window, self.on_move)
        g.set_scroll_callback(self.window, self.on_scroll)
        g.set_key_callback(self.window, self.on_key)

    def on_move(self, window: Any, x: float, y: float) -> None:
        g, v = self.glfw, self.viewer
        last, self.last = self.last, (x, y)
        if last is None:
            return
        dx, dy = x - last[0], y - last[1]
        if g.get_mouse_button(window, g.MOUSE_BUTTON_LEFT) == g.PRESS:
            v.set_mode(CameraMode.ORBIT)
            v.orbit.orbit(dx, dy)
        elif g.PRESS in (
            g.get_mouse_button(window, g.MOUSE_BUTTON_RIGHT),
            g.get_mouse_button(window, g.MOUSE_BUTTON_MIDDLE),
        ):
            v.set_mode(CameraMode.ORBIT)
            v.orbit.pan(dx, dy, max(1, g.get_window_size(window)[1]))

    def on_scroll(self, window: Any, dx: float, dy: float) -> None:
        self.viewer.set_mode(CameraMode.ORBIT)
        self.viewer.orbit.zoom(dy)

    def on_key(self, window: Any, key: int, scancode: int, action: int, mods: int) -> None:
        g, v = self.glfw, self.viewer
        if action != g.PRESS:
            return
        modes = {g.KEY_1: CameraMode.ORBIT, g.KEY_2: CameraMode.RIG, g.KEY_3: CameraMode.PATH,
                 g.KEY_4: CameraMode.LIGHT}  # fmt: skip
        layers = v.renderer.layers
        if key in modes:
            v.set_mode(modes[key])
        elif key == g.KEY_ESCAPE:
            g.set_window_should_close(window, True)
        elif key == g.KEY_M:
            layers.mesh = not layers.mesh
        elif key == g.KEY_B:
            layers.bones = not layers.bones
        elif key == g.KEY_G:
            layers.grid = not layers.grid
        elif key == g.KEY_J:
            layers.joint_axes = not layers.joint_axes
        elif key == g.KEY_H:
            v.show_hud = not v.show_hud
        elif key == g.KEY_L:
            v.rig.level()


def _rig_keys(glfw: Any, window: Any, viewer: Viewer, dt: float) -> None:
    """Held keys drive the cinematic rig smoothly (per second, not per key press)."""
    if viewer.mode is not CameraMode.RIG:
        return
    cam = viewer.rig
    step, turn = RIG_SPEED * dt, RIG_TURN * dt

    def held(key: int) -> float:
        return 1.0 if glfw.get_key(window, key) == glfw.PRESS else 0.0

    cam.dolly(step * (held(glfw.KEY_W) - held(glfw.KEY_S)))
    cam.track(step * (held(glfw.KEY_D) - held(glfw.KEY_A)))
    cam.crane(step * (held(glfw.KEY_R) - held(glfw.KEY_F)))
    cam.pan(turn * (held(glfw.KEY_LEFT) - held(glfw.KEY_RIGHT)))
    cam.tilt_by(turn * (held(glfw.KEY_UP) - held(glfw.KEY_DOWN)))
    zoom = held(glfw.KEY_X) - held(glfw.KEY_Z)
    if zoom:
        cam.zoom(cam.fov_y * (1.0 + 0.8 * dt * zoom))
    focus = held(glfw.KEY_PERIOD) - held(glfw.KEY_COMMA)
    if focus:
        cam.focus(cam.focus_distance + step * focus)
    opening = held(glfw.KEY_RIGHT_BRACKET) - held(glfw.KEY_LEFT_BRACKET)
    if opening:  # the lens opens or closes by APERTURE_SPEED per second
        cam.aperture = min(max(cam.aperture + APERTURE_SPEED * dt * opening, 0.0), 0.2)

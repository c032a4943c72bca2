"""Through the viewer and EGL: a squashed head renders lower and wider than at rest."""

from __future__ import annotations

import numpy as np
import pytest

from puppet.deform.config import DeformSection, DeformSpec
from puppet.rig.skeleton import Skeleton
from puppet.sink import Tick
from puppet.view.camera import Camera
from puppet.view.config import ViewSection
from puppet.view.mesh import rest_world
from puppet.view.renderer import BACKGROUND

pytestmark = pytest.mark.gl
W, H = 240, 240
TARGET = "deform.head_squash.amount"
HEAD = DeformSpec(
    name="head_squash", joint="head", size=(0.26, 0.25, 0.3), preset="squash",
    center=(0.0, 0.1, 0.02), anchor="start",
)  # fmt: skip


class _Box:
    """A mailbox holding one tick."""

    def __init__(self, tick: Tick) -> None:
        self.tick = tick

    def get(self) -> Tick:
        return self.tick


def test_a_squashed_head_renders_lower_and_wider(skeleton: Skeleton) -> None:
    try:
        from puppet.view.headless import egl_context

        gl = egl_context()
    except Exception as exc:  # no EGL / no GL 3.3 on this machine
        pytest.skip(f"no EGL OpenGL context: {exc}")
    from puppet.view.viewer import CameraMode, Viewer

    section = ViewSection(bones=False, grid=False, axes=False, targets=False, hud=False)
    viewer = Viewer(
        gl, skeleton, section, target_names=("head.x", TARGET), mesh_resolution=2,
        deform=DeformSection((HEAD,)),
    )  # fmt: skip
    viewer.mode = CameraMode.RIG
    head = rest_world(skeleton)[skeleton.index["head"], :3, 3]
    eye, look = head + np.array([0.0, 0.1, 1.2]), head + np.array([0.0, 0.1, 0.0])
    viewer.rig = Camera.looking_at(eye, look, fov_y=30.0)
    fbo = gl.framebuffer(
        color_attachments=[gl.renderbuffer((W, H), 4)],
        depth_attachment=gl.depth_renderbuffer((W, H)),
    )
    world = rest_world(skeleton)
    bg = np.array(BACKGROUND) * 255
    neck_row = int(viewer.rig.project(head[None], W, H)[0, 1])

    def head_extent(amount: float) -> tuple[int, int]:
        tick = Tick(1, 0.0, skeleton.rest_q.copy(), world, np.array([0.0, amount]),
                    np.zeros(0), np.zeros(0, dtype=bool))  # fmt: skip
        viewer.draw(_Box(tick), (W, H), fbo)  # type: ignore[arg-type]
        raw = fbo.read(components=3, alignment=1)
        img = np.frombuffer(raw, dtype=np.uint8).reshape(H, W, 3)[::-1]
        model = np.abs(img.astype(float) - bg).sum(axis=-1) > 30
        rows = np.flatnonzero(model[:neck_row].any(axis=1))
        top = int(rows.min())
        width = int(model[:neck_row].sum(axis=1).max())
        return top, width

    rest_top, rest_width = head_extent(1.0)
    squash_top, squash_width = head_extent(0.6)
    again_top, again_width = head_extent(1.0)  # back at rest: the buffer is restored
    assert squash_top > rest_top + 10  # lower (rows grow downwards)
    assert squash_width > rest_width * 1.15  # wider
    assert (again_top, again_width) == (rest_top, rest_width)
    assert len(viewer.deform_times) == 2  # deformed on a change only
    fbo.release()
    viewer.renderer.release()

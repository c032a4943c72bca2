"""Offscreen rendering through EGL: no display needed (CI, `puppet render`, benchmarks)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from puppet.rig.skeleton import Skeleton
from puppet.view.camera import Camera
from puppet.view.mesh import Mesh
from puppet.view.renderer import Renderer, Scene


def egl_context() -> Any:
    """A standalone GL 3.3+ context on EGL (Mesa llvmpipe works with no GPU and no X)."""
    import moderngl

    return moderngl.create_standalone_context(require=330, backend="egl")  # type: ignore[arg-type]


class OffscreenRenderer:
    """A renderer bound to an offscreen framebuffer of a fixed size; ``frame()`` reads RGB back."""

    def __init__(
        self,
        skeleton: Skeleton,
        mesh: Mesh | None,
        size: tuple[int, int] = (640, 480),
        ctx: Any = None,
    ) -> None:
        self.ctx = ctx if ctx is not None else egl_context()
        self.size = size
        self.renderer = Renderer(self.ctx, skeleton, mesh)
        self.fbo = self.ctx.framebuffer(
            color_attachments=[self.ctx.renderbuffer(size, 4)],
            depth_attachment=self.ctx.depth_renderbuffer(size),
        )

    def draw(self, scene: Scene, camera: Camera) -> None:
        self.renderer.render(scene, camera, self.size, fbo=self.fbo)

    def read(self) -> np.ndarray:
        """The framebuffer as ``(h, w, 3)`` uint8, row 0 at the top."""
        w, h = self.size
        raw = self.fbo.read(components=3, alignment=1)
        return np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)[::-1].copy()

    def frame(self, scene: Scene, camera: Camera) -> np.ndarray:
        self.draw(scene, camera)
        return self.read()

    def overlay(self, rgba: np.ndarray, x: int = 0, y: int = 0) -> None:
        self.fbo.use()
        self.renderer.draw_overlay(rgba, x, y, self.size)

    def release(self) -> None:
        self.renderer.release()
        self.fbo.release()


def save_png(pixels: np.ndarray, path: Path) -> None:
    from PIL import Image

    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(pixels).save(path)

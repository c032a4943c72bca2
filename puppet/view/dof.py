"""Depth of field: a post-process pass that blurs by each pixel's circle of confusion.

A thin lens of aperture diameter A focused at distance S images a point at
distance d as a disc; seen from the camera its angular size is
A·|1/d − 1/S|, so on the picture its diameter in pixels is

    c(d) = A · |1/d − 1/S| · f_px,   f_px = (height / 2) / tan(fov_y / 2),

capped at ``max_blur_px``. The scene is drawn into colour and depth textures;
the pass reads each pixel's depth back into a distance, and gathers the
colours of a disc of samples (a golden-angle spiral), each sample counted
where its own circle reaches this pixel. A sample behind this pixel spreads
no further than this pixel's own circle, so a sharp subject does not pick up
the blurred background, while a blurred foreground does spill over a sharp
one, as a lens does. Aperture 0 is a pinhole: the pass is skipped.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from puppet.view.camera import Camera

SAMPLES = 64

DOF_VERTEX = """
#version 330
in vec2 in_pos;
out vec2 v_uv;
void main() {
    v_uv = in_pos * 0.5 + 0.5;
    gl_Position = vec4(in_pos, 0.0, 1.0);
}
"""

DOF_FRAGMENT = """
#version 330
#define SAMPLES {samples}
uniform sampler2D color;
uniform sampler2D depth;
uniform vec2 texel;           // 1 / size
uniform float near;
uniform float far;
uniform float inv_focus;      // 1 / S
uniform float lens_px;        // A · f_px
uniform float max_coc;        // pixels (diameter)
uniform vec2 disc[SAMPLES];   // unit-disc sample offsets
in vec2 v_uv;
out vec4 f_color;

float distance_at(vec2 uv) {{
    float z = texture(depth, uv).r * 2.0 - 1.0;
    return 2.0 * near * far / (far + near - z * (far - near));
}}

float coc(float d) {{
    return min(lens_px * abs(1.0 / d - inv_focus), max_coc);
}}

void main() {{
    float d0 = distance_at(v_uv);
    float r0 = 0.5 * coc(d0);
    vec3 sum = texture(color, v_uv).rgb;
    float weight = 1.0;
    float reach_max = 0.5 * max_coc;
    for (int i = 0; i < SAMPLES; ++i) {{
        vec2 off = disc[i] * reach_max;
        vec2 uv = v_uv + off * texel;
        float d = distance_at(uv);
        float r = 0.5 * coc(d);
        float reach = d < d0 ? r : min(r, r0);   // behind us: no further than our circle
        float w = clamp(reach - length(off) + 0.5, 0.0, 1.0);
        sum += texture(color, uv).rgb * w;
        weight += w;
    }}
    f_color = vec4(sum / weight, 1.0);
}}
"""


def spiral(n: int = SAMPLES) -> np.ndarray:
    """``n`` points evenly over the unit disc (Vogel's golden-angle spiral)."""
    k = np.arange(n) + 0.5
    r = np.sqrt(k / n)
    a = k * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([r * np.cos(a), r * np.sin(a)], axis=1)


def circle_of_confusion(camera: Camera, distance: np.ndarray, height_px: int) -> np.ndarray:
    """The blur disc's diameter in pixels at ``distance`` (m) for this camera (uncapped)."""
    f_px = (height_px / 2.0) / math.tan(math.radians(camera.fov_y) / 2.0)
    d = np.maximum(np.asarray(distance, dtype=float), 1e-6)
    return np.asarray(camera.aperture * np.abs(1.0 / d - 1.0 / camera.focus_distance) * f_px)


class DepthOfField:
    """The scene's offscreen colour and depth, and the pass that blurs them into a target."""

    def __init__(self, ctx: Any, max_blur_px: float = 16.0) -> None:
        import moderngl

        self._mgl = moderngl
        self.ctx = ctx
        self.max_blur_px = max_blur_px
        self.prog = ctx.program(
            vertex_shader=DOF_VERTEX, fragment_shader=DOF_FRAGMENT.format(samples=SAMPLES)
        )
        self.prog["disc"].write(spiral().astype(np.float32).tobytes())
        tri = np.array([-1.0, -1.0, 3.0, -1.0, -1.0, 3.0], dtype=np.float32)
        self._vbo = ctx.buffer(tri.tobytes())
        self._vao = ctx.vertex_array(self.prog, [(self._vbo, "2f", "in_pos")])
        self._size: tuple[int, int] | None = None
        self._objs: list[Any] = []
        self.fbo: Any = None

    def scene_target(self, size: tuple[int, int]) -> Any:
        """The framebuffer to draw the scene into (colour + depth textures of ``size``)."""
        if self._size != size:
            self._release_targets()
            color = self.ctx.texture(size, 4)
            depth = self.ctx.depth_texture(size)
            depth.compare_func = ""  # read depth values, not shadow comparisons
            for tex in (color, depth):
                tex.filter = (self._mgl.NEAREST, self._mgl.NEAREST)
                tex.repeat_x = tex.repeat_y = False
            self.fbo = self.ctx.framebuffer(color_attachments=[color], depth_attachment=depth)
            self._objs = [self.fbo, color, depth]
            self._size = size
        return self.fbo

    def apply(self, camera: Camera, target: Any) -> None:
        """Blur the scene target's picture into ``target`` (a framebuffer, or the screen)."""
        assert self._size is not None, "draw into scene_target() first"
        w, h = self._size
        f_px = (h / 2.0) / math.tan(math.radians(camera.fov_y) / 2.0)
        target.use()
        self.ctx.viewport = (0, 0, w, h)
        self.ctx.disable(self._mgl.DEPTH_TEST | self._mgl.BLEND)
        _, color, depth = self._objs
        color.use(0)
        depth.use(1)
        p = self.prog
        p["color"].value = 0
        p["depth"].value = 1
        p["texel"].value = (1.0 / w, 1.0 / h)
        p["near"].value = float(camera.near)
        p["far"].value = float(camera.far)
        p["inv_focus"].value = 1.0 / max(float(camera.focus_distance), 1e-6)
        p["lens_px"].value = float(camera.aperture) * f_px
        p["max_coc"].value = float(self.max_blur_px)
        self._vao.render(self._mgl.TRIANGLES)
        self.ctx.enable(self._mgl.DEPTH_TEST)

    def _release_targets(self) -> None:
        for obj in self._objs:
            obj.release()
        self._objs = []
        self._size = None

    def release(self) -> None:
        self._release_targets()
        self._vao.release()
        self._vbo.release()
        self.prog.release()

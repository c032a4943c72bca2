"""Draws a pose with moderngl into whatever framebuffer is bound: window or offscreen.

The renderer owns GPU buffers for one skeleton and its mesh. Per frame it
uploads only the skinning matrices (one small uniform block) and the line
arrays; the mesh itself stays on the GPU and is skinned in the vertex shader.
Bind positions and normals are re-uploaded only when a lattice deforms them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from puppet.rig.skeleton import Skeleton
from puppet.view import geometry, shaders
from puppet.view.camera import Camera, Light
from puppet.view.mesh import Mesh, skin_matrices

BACKGROUND = (0.11, 0.12, 0.14)


@dataclass
class Layers:
    """What to draw. The bones preview alone is the fastest view (previewing with bones, as a shot is blocked)."""

    mesh: bool = True
    bones: bool = True
    grid: bool = True
    axes: bool = True
    targets: bool = True
    joint_axes: bool = False


@dataclass
class Scene:
    """One frame's content: the pose's world matrices plus IK targets and the effectors
    that chase them (drawn as crosses joined by a line: the IK error made visible)."""

    world: np.ndarray
    targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    effectors: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    shapes: Mapping[str, float] = field(default_factory=dict)  # shape.* / expr.* target values


def _gl(m: np.ndarray) -> bytes:
    """Row-major numpy matrices → the column-major float32 bytes GL expects."""
    return np.ascontiguousarray(np.swapaxes(m, -1, -2), dtype=np.float32).tobytes()


class _Stream:
    """A growable dynamic vertex buffer and its VAO."""

    def __init__(
        self, ctx: Any, program: Any, fmt: str, attrs: tuple[str, ...], stride: int
    ) -> None:
        self.ctx, self.program, self.fmt, self.attrs, self.stride = ctx, program, fmt, attrs, stride
        self.capacity = 0
        self.buffer: Any = None
        self.vao: Any = None

    def draw(self, data: np.ndarray, mode: int) -> None:
        if len(data) == 0:
            return
        raw = np.ascontiguousarray(data, dtype=np.float32).tobytes()
        if len(raw) > self.capacity:
            if self.buffer is not None:
                self.vao.release()
                self.buffer.release()
            self.capacity = max(len(raw), 2 * self.capacity, 4096)
            self.buffer = self.ctx.buffer(reserve=self.capacity, dynamic=True)
            self.vao = self.ctx.vertex_array(self.program, [(self.buffer, self.fmt, *self.attrs)])
        self.buffer.write(raw)
        self.vao.render(mode, vertices=len(data))

    def release(self) -> None:
        if self.buffer is not None:
            self.vao.release()
            self.buffer.release()


class Renderer:
    """moderngl drawing for one skeleton: skinned mesh, bones, grid, axes, targets, HUD."""

    def __init__(self, ctx: Any, skeleton: Skeleton, mesh: Mesh | None = None) -> None:
        import moderngl

        self._mgl = moderngl
        self.ctx = ctx
        self.skeleton = skeleton
        self.mesh = mesh
        self.layers = Layers()
        self.light = Light()
        self.background = BACKGROUND
        self._static: list[Any] = []  # GL objects to release with the renderer
        self._grid = geometry.grid_lines()
        self._axes = geometry.axes_lines()
        self._lit = ctx.program(
            vertex_shader=shaders.FLAT_VERTEX, fragment_shader=shaders.LIT_FRAGMENT
        )
        self._lines = ctx.program(
            vertex_shader=shaders.LINE_VERTEX, fragment_shader=shaders.LINE_FRAGMENT
        )
        self._line_stream = _Stream(ctx, self._lines, "3f 3f", ("in_pos", "in_color"), 24)
        # Grid and axes never change: static buffers, uploaded once.
        self._grid_vao = self._static_lines(self._grid)
        self._axes_vao = self._static_lines(self._axes)
        self._tri_stream = _Stream(
            ctx, self._lit, "3f 3f 3f", ("in_pos", "in_normal", "in_color"), 36
        )
        self._skinned: Any = None
        self.character: Any = None  # a CharacterDrawer: a figure from a file, drawn instead
        if mesh is not None:
            self._init_mesh(mesh)
        self._hud_prog = ctx.program(
            vertex_shader=shaders.HUD_VERTEX, fragment_shader=shaders.HUD_FRAGMENT
        )
        quad = np.array([0, 0, 1, 0, 0, 1, 1, 1], dtype=np.float32)
        self._hud_vbo = ctx.buffer(quad.tobytes())
        self._hud_vao = ctx.vertex_array(self._hud_prog, [(self._hud_vbo, "2f", "in_uv")])
        self._hud_tex: Any = None
        self._hud_image: np.ndarray | None = None  # what the texture holds
        self.dof: Any = None  # the depth-of-field pass, made for the first camera with an aperture
        self.dof_max_blur_px = 16.0

    def _static_lines(self, data: np.ndarray) -> Any:
        buffer = self.ctx.buffer(np.ascontiguousarray(data, dtype=np.float32).tobytes())
        self._static.append(buffer)
        vao = self.ctx.vertex_array(self._lines, [(buffer, "3f 3f", "in_pos", "in_color")])
        self._static.append(vao)
        return vao

    def _init_mesh(self, mesh: Mesh) -> None:
        ctx = self.ctx
        n = self.skeleton.n_joints
        prog = ctx.program(
            vertex_shader=shaders.SKINNED_VERTEX.format(n_joints=n),
            fragment_shader=shaders.LIT_FRAGMENT,
        )
        self._skinned = prog

        def f32(a: np.ndarray) -> bytes:
            return np.ascontiguousarray(a, dtype=np.float32).tobytes()

        # Bind positions and normals in their own dynamic buffers: a lattice deformation
        # (puppet.deform) re-uploads only them; colours, weights and joints stay put.
        self._mesh_pos = ctx.buffer(f32(mesh.positions), dynamic=True)
        self._mesh_nrm = ctx.buffer(f32(mesh.normals), dynamic=True)
        self._mesh_vbo = ctx.buffer(f32(np.concatenate([mesh.colors, mesh.weights], axis=1)))
        self._mesh_jbo = ctx.buffer(np.ascontiguousarray(mesh.joints, dtype=np.int32).tobytes())
        self._mesh_ibo = ctx.buffer(np.ascontiguousarray(mesh.indices, dtype=np.uint32).tobytes())
        self._mesh_vao = ctx.vertex_array(
            prog,
            [
                (self._mesh_pos, "3f", "in_pos"),
                (self._mesh_nrm, "3f", "in_normal"),
                (self._mesh_vbo, "3f 4f", "in_color", "in_weights"),
                (self._mesh_jbo, "4i", "in_joints"),
            ],
            index_buffer=self._mesh_ibo,
            index_element_size=4,
            skip_errors=True,
        )
        self._bones_ubo = ctx.buffer(reserve=64 * n, dynamic=True)
        prog["Bones"].binding = 0

    def update_mesh(self, positions: np.ndarray, normals: np.ndarray | None = None) -> None:
        """Replace the mesh's bind-pose positions (and normals), e.g. after a lattice moved."""
        if self._skinned is None:
            return
        self._mesh_pos.write(np.ascontiguousarray(positions, dtype=np.float32).tobytes())
        if normals is not None:
            self._mesh_nrm.write(np.ascontiguousarray(normals, dtype=np.float32).tobytes())

    # --- drawing -------------------------------------------------------------------
    def render(self, scene: Scene, camera: Camera, size: tuple[int, int], fbo: Any = None) -> None:
        """Clear and draw the scene into ``fbo`` (default: the context's bound screen).

        A camera with an aperture draws into the depth-of-field pass's textures
        first and the blurred picture lands in ``fbo``.
        """
        target = fbo if fbo is not None else self.ctx.screen
        if camera.aperture > 0.0 and target is not None:
            from puppet.view.dof import DepthOfField

            if self.dof is None:
                self.dof = DepthOfField(self.ctx, self.dof_max_blur_px)
            self.dof.max_blur_px = self.dof_max_blur_px
            self._draw(scene, camera, size, self.dof.scene_target(size))
            self.dof.apply(camera, target)
        else:
            self._draw(scene, camera, size, target)

    def _draw(self, scene: Scene, camera: Camera, size: tuple[int, int], target: Any) -> None:
        mgl = self._mgl
        if target is not None:
            target.use()
        width, height = size
        self.ctx.viewport = (0, 0, width, height)
        self.ctx.clear(*self.background, 1.0, depth=1.0)
        self.ctx.enable(mgl.DEPTH_TEST)
        self.ctx.disable(mgl.CULL_FACE | mgl.BLEND)
        vp = _gl(camera.view_projection(width / height))
        light = tuple(float(v) for v in self.light.position)
        layers = self.layers
        self._lines["view_proj"].write(vp)
        self._lit["view_proj"].write(vp)
        self._lit["light_pos"].value = light
        if layers.grid:
            self._grid_vao.render(mgl.LINES)
        if layers.axes:
            self._axes_vao.render(mgl.LINES)
        world = scene.world
        if layers.mesh and self.character is not None:
            self.character.draw(world, vp, light, scene.shapes)
        elif layers.mesh and self._skinned is not None and self.mesh is not None:
            self._bones_ubo.write(_gl(skin_matrices(world, self.mesh.inverse_bind)))
            self._bones_ubo.bind_to_uniform_block(0)
            self._skinned["view_proj"].write(vp)
            self._skinned["light_pos"].value = light
            # The character is closed and wound counter-clockwise outside: cull its backs
            # (halves the rasteriser's work on software GL).
            self.ctx.enable(mgl.CULL_FACE)
            self._mesh_vao.render(mgl.TRIANGLES)
            self.ctx.disable(mgl.CULL_FACE)
        elif layers.bones:
            self._tri_stream.draw(
                geometry.bone_octahedra(world, self.skeleton.parents), mgl.TRIANGLES
            )
        if layers.bones or layers.targets or layers.joint_axes:
            # Bones over the skin and targets always visible: an x-ray pass.
            self.ctx.disable(mgl.DEPTH_TEST)
            lines = [np.zeros((0, 6), dtype=np.float32)]
            if layers.bones:
                lines.append(geometry.bone_lines(world, self.skeleton.parents))
            if layers.joint_axes:
                lines.append(geometry.joint_axes(world))
            if layers.targets and len(scene.targets):
                lines.append(geometry.cross_markers(scene.targets, color=geometry.TARGET_COLOR))
                if len(scene.effectors) == len(scene.targets):
                    lines.append(
                        geometry.cross_markers(scene.effectors, 0.025, geometry.GOAL_COLOR)
                    )
                    err = geometry._lines(scene.effectors, scene.targets, np.full(3, 0.8))
                    lines.append(err)
            self._line_stream.draw(np.concatenate(lines), mgl.LINES)
            self.ctx.enable(mgl.DEPTH_TEST)

    def draw_overlay(self, rgba: np.ndarray, x: int, y: int, size: tuple[int, int]) -> None:
        """Blend a premultiplied RGBA image ``(h, w, 4)`` uint8 at pixel (x, y) from the top-left.

        The image is uploaded when it is another array than last time's: pass a
        new array for new content, not the old one changed in place.
        """
        mgl = self._mgl
        h, w = rgba.shape[:2]
        if self._hud_tex is None or self._hud_tex.size != (w, h):
            if self._hud_tex is not None:
                self._hud_tex.release()
            self._hud_tex = self.ctx.texture((w, h), 4)
            self._hud_tex.filter = (mgl.NEAREST, mgl.NEAREST)
            self._hud_image = None
        if rgba is not self._hud_image:  # the HUD is redrawn a few times a second, not per frame
            self._hud_tex.write(np.ascontiguousarray(rgba, dtype=np.uint8).tobytes())
            self._hud_image = rgba
        self.ctx.disable(mgl.DEPTH_TEST)
        self.ctx.enable(mgl.BLEND)
        self.ctx.blend_func = (mgl.ONE, mgl.ONE_MINUS_SRC_ALPHA)
        self._hud_tex.use(0)
        self._hud_prog["image"].value = 0
        self._hud_prog["rect"].value = (float(x), float(y), float(w), float(h))
        self._hud_prog["viewport"].value = (float(size[0]), float(size[1]))
        self._hud_vao.render(mgl.TRIANGLE_STRIP)
        self.ctx.disable(mgl.BLEND)
        self.ctx.enable(mgl.DEPTH_TEST)

    def release(self) -> None:
        if self.character is not None:
            self.character.release()
        if self.dof is not None:
            self.dof.release()
        self._line_stream.release()
        self._tri_stream.release()
        for obj in reversed(self._static):  # each VAO before its buffer
            obj.release()
        self._static.clear()

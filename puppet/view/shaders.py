"""GLSL 330 sources: linear-blend skinned mesh, flat-shaded triangles, lines, HUD overlay."""

from __future__ import annotations

# Skinning matrices live in a uniform block (std140: mat4 array stride 64 bytes).
# N_JOINTS is substituted per skeleton, so any rig up to the block size limit works.
SKINNED_VERTEX = """
#version 330
#define N_JOINTS {n_joints}
layout(std140) uniform Bones {{ mat4 bones[N_JOINTS]; }};
uniform mat4 view_proj;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
in vec4 in_weights;
in ivec4 in_joints;
out vec3 v_normal;
out vec3 v_color;
out vec3 v_world;
void main() {{
    mat4 skin = in_weights.x * bones[in_joints.x] + in_weights.y * bones[in_joints.y]
              + in_weights.z * bones[in_joints.z] + in_weights.w * bones[in_joints.w];
    vec4 world = skin * vec4(in_pos, 1.0);
    v_world = world.xyz;
    v_normal = mat3(skin) * in_normal;
    v_color = in_color;
    gl_Position = view_proj * world;
}}
"""

FLAT_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_pos;
in vec3 in_normal;
in vec3 in_color;
out vec3 v_normal;
out vec3 v_color;
out vec3 v_world;
void main() {
    v_world = in_pos;
    v_normal = in_normal;
    v_color = in_color;
    gl_Position = view_proj * vec4(in_pos, 1.0);
}
"""

# Key light from the spotlight's position, sky/ground hemisphere fill.
LIT_FRAGMENT = """
#version 330
uniform vec3 light_pos;
in vec3 v_normal;
in vec3 v_color;
in vec3 v_world;
out vec4 f_color;
void main() {
    vec3 n = normalize(v_normal);
    vec3 l = normalize(light_pos - v_world);
    float key = abs(dot(n, l));
    float sky = 0.5 + 0.5 * n.y;
    vec3 c = v_color * (0.4 + 0.15 * sky + 0.55 * key);
    f_color = vec4(c, 1.0);
}
"""

LINE_VERTEX = """
#version 330
uniform mat4 view_proj;
in vec3 in_pos;
in vec3 in_color;
out vec3 v_color;
void main() {
    v_color = in_color;
    gl_Position = view_proj * vec4(in_pos, 1.0);
}
"""

LINE_FRAGMENT = """
#version 330
in vec3 v_color;
out vec4 f_color;
void main() { f_color = vec4(v_color, 1.0); }
"""

# The HUD: a premultiplied RGBA texture placed at a pixel rectangle.
HUD_VERTEX = """
#version 330
uniform vec4 rect;  // x, y (pixels from the top-left), width, height
uniform vec2 viewport;
in vec2 in_uv;
out vec2 v_uv;
void main() {
    vec2 px = rect.xy + in_uv * rect.zw;
    vec2 ndc = vec2(px.x / viewport.x * 2.0 - 1.0, 1.0 - px.y / viewport.y * 2.0);
    v_uv = in_uv;
    gl_Position = vec4(ndc, 0.0, 1.0);
}
"""

HUD_FRAGMENT = """
#version 330
uniform sampler2D image;
in vec2 v_uv;
out vec4 f_color;
void main() { f_color = texture(image, v_uv); }
"""

#version 460
// Camera G-buffer: albedo and world normal (depth in the depth attachment).
#extension GL_GOOGLE_include_directive : require
#include "shafts_surface.glsl"

layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec2 v_uv;
layout(location = 2) in vec3 v_color;
layout(location = 3) flat in uint v_material;

layout(location = 0) out vec4 out_albedo;
layout(location = 1) out vec4 out_normal;

void main() {
    vec4 s = shaft_surface(v_material, v_uv, v_color);
    if (s.a == 0.0) discard;
    out_albedo = vec4(s.rgb, 1.0);
    out_normal = vec4(normalize(v_normal), 1.0);
}

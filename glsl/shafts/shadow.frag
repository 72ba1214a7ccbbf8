#version 460
// Depth-only shadow map: alpha-cutout texels (leaf cards) let the light through.
#extension GL_GOOGLE_include_directive : require
#include "shafts_surface.glsl"

layout(location = 1) in vec2 v_uv;
layout(location = 2) in vec3 v_color;
layout(location = 3) flat in uint v_material;

void main() {
    if (shaft_surface(v_material, v_uv, v_color).a == 0.0) discard;
}

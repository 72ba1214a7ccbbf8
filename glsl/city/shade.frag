#version 460
// Pass 2: the ordinary z-buffer, but a building fragment survives only where pass 1's
// mask chose its building; context geometry is never masked. Lambert + ambient shading.
#extension GL_GOOGLE_include_directive : require
#include "city.glsl"

layout(set = 0, binding = 3, r32ui) uniform readonly uimage2D mask;

layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec3 v_color;
layout(location = 2) flat in uint v_building;

layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_id;

void main() {
    if (frame.flags.y != 0u && v_building != CITY_CONTEXT) {
        if (imageLoad(mask, ivec2(gl_FragCoord.xy)).x != v_building) discard;
    }
    vec3 n = normalize(v_normal);
    float ndl = abs(dot(n, frame.light.xyz)); // two-sided: no culling
    out_color = vec4(v_color * (frame.light.w + (1.0 - frame.light.w) * ndl), 1.0);
    out_id = v_building;
}

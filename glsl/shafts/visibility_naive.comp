#version 460
// Naive average visibility (the reference): V̄ = (1/N) Σ_k V(eye + s (k + ½)/N · ω).
// CPU twin: scatter::visibility_naive.
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
layout(std430, binding = 1) readonly buffer ShadowBuf { float shadow[]; };
layout(std430, binding = 2) readonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 3) writeonly buffer VisBuf { float vis[]; };

float lit(vec3 t) {
    uint n = frame.size.z;
    if (!(t.x >= 0.0 && t.y >= 0.0)) return 1.0;
    float fx = floor(t.x), fy = floor(t.y);
    if (fx >= float(n) || fy >= float(n)) return 1.0;
    float z = shadow[uint(fy) * n + uint(fx)];
    return t.z > z + frame.light_dir.w ? 0.0 : 1.0;
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= frame.size.x || p.y >= frame.size.y) return;
    uint o = p.y * frame.size.x + p.x;
    vec3 dir = shaft_ray_dir(frame, p.x, p.y);
    float s = shaft_ray_length(frame, dir, depth[o]);
    uint steps = frame.size.w;
    float sum = 0.0;
    for (uint k = 0u; k < steps; ++k) {
        vec3 q = frame.eye.xyz + dir * (s * (float(k) + 0.5) / float(steps));
        sum += lit(shaft_to_texel(frame, q));
    }
    vis[o] = sum / float(steps);
}

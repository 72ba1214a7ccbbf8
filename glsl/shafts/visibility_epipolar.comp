#version 460
// V̄ by the epipolar 1D min–max trees (CPU twin: epipolar_minmax::ray_visibility).
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"
#include "portable.glsl"
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
layout(std430, binding = 1) readonly buffer MipBuf { vec2 mips[]; };
layout(std430, binding = 2) readonly buffer LevelBuf { uvec4 levels[]; }; // offset, row length
layout(std430, binding = 3) readonly buffer StartBuf { float r_start[]; };
layout(std430, binding = 4) readonly buffer ShadowBuf { float shadow[]; };
layout(std430, binding = 5) readonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 6) writeonly buffer VisBuf { float vis[]; };
layout(push_constant) uniform Push { uint slices; } pc;

const float TAU = 6.28318530717959;

float lit_at(vec3 t) {
    uint n = frame.size.z;
    if (!(t.x >= 0.0 && t.y >= 0.0)) return 1.0;
    float fx = floor(t.x), fy = floor(t.y);
    if (fx >= float(n) || fy >= float(n)) return 1.0;
    return t.z > shadow[uint(fy) * n + uint(fx)] + frame.light_dir.w ? 0.0 : 1.0;
}

float row_lit(vec2 d2, float len, float za, float dz, float bias) {
    float theta = atan(d2.y, d2.x);
    float kf = round(theta / TAU * float(pc.slices));
    uint k = uint(vw_floor_mod(int(kf), int(pc.slices)));
    float r0 = r_start[k];
    float lit = clamp(r0, 0.0, len);
    uint top = uint(levels.length()) - 1u;
    uvec2 stack[40];
    uint sp = 0u;
    stack[sp++] = uvec2(top, 0u);
    while (sp > 0u) {
        uvec2 e = stack[--sp];
        uint l = e.x, i = e.y;
        uvec4 lv = levels[l];
        float size = float(1u << l);
        float a = max(r0 + float(i) * size, 0.0), b = min(r0 + (float(i) + 1.0) * size, len);
        if (b <= a) continue;
        float z0 = za + a * dz, z1 = za + b * dz;
        vec2 mm = mips[lv.x + k * lv.y + i];
        if (max(z0, z1) <= mm.x + bias) {
            lit += b - a;
        } else if (min(z0, z1) > mm.y + bias) {
        } else if (l == 0u) {
            float rc = (mm.x + bias - za) / dz;
            lit += clamp(dz > 0.0 ? rc - a : b - rc, 0.0, b - a);
        } else {
            uint child = levels[l - 1u].y;
            // Same push order as the CPU; the stack holds ≤ levels + 1 entries.
            for (uint c = 0u; c < 2u; ++c) {
                uint ci = 2u * i + c;
                if (ci < child && sp < 40u) stack[sp++] = uvec2(l - 1u, ci);
            }
        }
    }
    return lit / len;
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= frame.size.x || p.y >= frame.size.y) return;
    uint o = p.y * frame.size.x + p.x;
    vec3 dir = shaft_ray_dir(frame, p.x, p.y);
    float s = shaft_ray_length(frame, dir, depth[o]);
    vec3 a = shaft_to_texel(frame, frame.eye.xyz);
    vec3 b = shaft_to_texel(frame, frame.eye.xyz + dir * s);
    vec2 d2 = b.xy - a.xy;
    float len = length(d2);
    vis[o] = len < 1e-4 ? lit_at((a + b) * 0.5) : row_lit(d2, len, a.z, (b.z - a.z) / len, frame.light_dir.w);
}

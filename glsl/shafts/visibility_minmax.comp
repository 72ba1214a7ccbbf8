#version 460
// Accelerated average visibility: the exact lit fraction of each view segment in
// shadow-map texel space by descending the min–max mipmaps (CPU twin:
// scatter::segment_lit_fraction). Fully lit / fully shadowed blocks resolve at once;
// mixed blocks descend; single texels are split where the segment depth crosses.
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
layout(std430, binding = 1) readonly buffer MipBuf { vec2 mips[]; };
layout(std430, binding = 2) readonly buffer LevelBuf { uvec4 levels[]; }; // offset, w, h
layout(std430, binding = 3) readonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 4) writeonly buffer VisBuf { float vis[]; };

const uint STACK = 64u;

vec2 slab(float a, float d, float lo, float hi, float t0, float t1) {
    if (d == 0.0) return (a >= lo && a < hi) ? vec2(t0, t1) : vec2(1.0, 0.0);
    float ta = (lo - a) / d, tb = (hi - a) / d;
    return vec2(max(t0, min(ta, tb)), min(t1, max(ta, tb)));
}

float segment_lit(vec3 a, vec3 b, float bias) {
    vec3 d = b - a;
    uint top = uint(levels.length()) - 1u;
    float w0 = float(levels[0].y), h0 = float(levels[0].z);
    vec2 r = slab(a.x, d.x, 0.0, w0, 0.0, 1.0);
    r = slab(a.y, d.y, 0.0, h0, r.x, r.y);
    float inside = max(r.y - r.x, 0.0);
    if (inside <= 0.0) return 1.0;
    float lit = 1.0 - inside;
    uvec3 stack[STACK];
    uint sp = 0u;
    stack[sp++] = uvec3(top, 0u, 0u);
    while (sp > 0u) {
        uvec3 e = stack[--sp];
        uint l = e.x;
        uvec4 lv = levels[l];
        float size = float(1u << l);
        float x0 = float(e.y) * size, y0 = float(e.z) * size;
        vec2 t = slab(a.x, d.x, x0, min(x0 + size, w0), r.x, r.y);
        t = slab(a.y, d.y, y0, min(y0 + size, h0), t.x, t.y);
        if (t.y <= t.x) continue;
        float za = a.z + t.x * d.z, zb = a.z + t.y * d.z;
        vec2 mm = mips[lv.x + e.z * lv.y + e.y];
        if (max(za, zb) <= mm.x + bias) {
            lit += t.y - t.x;
        } else if (min(za, zb) > mm.y + bias) {
        } else if (l == 0u) {
            float zs = mm.x + bias;
            float tc = (zs - a.z) / d.z;
            lit += clamp(d.z > 0.0 ? tc - t.x : t.y - tc, 0.0, t.y - t.x);
        } else {
            uvec4 child = levels[l - 1u];
            // Same push order as the CPU (cy outer, cx inner), so the sums match.
            // The stack never holds more than 3·levels + 1 entries (≤ 43 at 16384²).
            for (int c = 0; c < 4; ++c) {
                uint nx = e.y * 2u + uint(c & 1), ny = e.z * 2u + uint(c >> 1);
                if (nx < child.y && ny < child.z && sp < STACK) stack[sp++] = uvec3(l - 1u, nx, ny);
            }
        }
    }
    return lit;
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= frame.size.x || p.y >= frame.size.y) return;
    uint o = p.y * frame.size.x + p.x;
    vec3 dir = shaft_ray_dir(frame, p.x, p.y);
    float s = shaft_ray_length(frame, dir, depth[o]);
    vec3 a = shaft_to_texel(frame, frame.eye.xyz);
    vec3 b = shaft_to_texel(frame, frame.eye.xyz + dir * s);
    vis[o] = segment_lit(a, b, frame.light_dir.w);
}

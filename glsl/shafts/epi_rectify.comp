#version 460
// Epipolar rectification (CPU twin: EpipolarMips::build): sample m of row k is the
// shadow-map texel under epipole + (r0 + m + ½)·u_k, r0 where the row enters the map;
// samples past the row's end hold FAR (lit). Writes level 0 as (depth, depth).
layout(local_size_x = 64) in;

layout(std430, binding = 0) readonly buffer ShadowBuf { float shadow[]; };
layout(std430, binding = 1) readonly buffer DirBuf { vec2 dirs[]; };
layout(std430, binding = 2) writeonly buffer MipBuf { vec2 mips[]; };
layout(std430, binding = 3) writeonly buffer StartBuf { float r_start[]; };
// Only rows first_row .. first_row + gl_NumWorkGroups.y (mod slices) are rectified: the
// rows the image's rays can snap to.
layout(push_constant) uniform Push { vec2 epipole; uint n, slices, samples, first_row; } pc;

const float FAR = 3.0e38;

void main() {
    uint m = gl_GlobalInvocationID.x, k = (pc.first_row + gl_GlobalInvocationID.y) % pc.slices;
    if (m >= pc.samples) return;
    vec2 e = pc.epipole, u = dirs[k];
    float n = float(pc.n);
    float r0 = 0.0, r1 = 3.4e38;
    bool empty = false;
    for (int a = 0; a < 2; ++a) {
        float p = e[a], d = u[a];
        if (abs(d) < 1e-12) {
            if (!(p >= 0.0 && p < n)) empty = true;
        } else {
            float ta = (0.0 - p) / d, tb = (n - p) / d;
            r0 = max(r0, min(ta, tb));
            r1 = min(r1, max(ta, tb));
        }
    }
    if (empty) { r0 = 1.0; r1 = 0.0; }
    if (m == 0u) r_start[k] = r0;
    float v = FAR;
    if (r1 > r0) {
        uint count = min(uint(ceil(r1 - r0)), pc.samples);
        if (m < count) {
            vec2 p = e + u * (r0 + float(m) + 0.5);
            float x = clamp(floor(p.x), 0.0, n - 1.0), y = clamp(floor(p.y), 0.0, n - 1.0);
            v = shadow[uint(y) * pc.n + uint(x)];
        }
    }
    mips[k * pc.samples + m] = vec2(v);
}

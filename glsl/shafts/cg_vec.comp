#version 460
// CGLS vector updates: phase 0 x += α p, r −= α q; phase 1 p = s + β p (skipped once
// done); phase 2 p = s (start).
layout(local_size_x = 64) in;

layout(push_constant) uniform Push { uint texels; uint nrays; uint phase; uint pad; } pc;

layout(std430, set = 0, binding = 0) buffer X { float x[]; };
layout(std430, set = 0, binding = 1) buffer P { float p[]; };
layout(std430, set = 0, binding = 2) buffer Rr { float r[]; };
layout(std430, set = 0, binding = 3) readonly buffer Q { float q[]; };
layout(std430, set = 0, binding = 4) readonly buffer Sv { float sv[]; };
layout(std430, set = 0, binding = 5) readonly buffer S { float s[]; };

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (pc.phase == 0u) {
        float alpha = s[6];
        if (i < pc.texels) x[i] += alpha * p[i];
        if (i < pc.nrays) r[i] -= alpha * q[i];
    } else if (pc.phase == 1u) {
        if (i < pc.texels && s[8] == 0.0) p[i] = sv[i] + s[7] * p[i];
    } else if (i < pc.texels) {
        p[i] = sv[i];
    }
}

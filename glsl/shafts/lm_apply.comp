#version 460
// T x, one thread per ray: Σ_j w_kj x[τ_kj] in step order (as LightTransport::apply);
// mode 1 writes the residual b − T x instead.
layout(local_size_x = 64) in;

layout(push_constant) uniform Push { uint steps; uint nrays; uint mode; uint pad; } pc;

layout(std430, set = 0, binding = 0) readonly buffer Idx { int idx[]; };
layout(std430, set = 0, binding = 1) readonly buffer W { float wt[]; };
layout(std430, set = 0, binding = 2) readonly buffer X { float x[]; };
layout(std430, set = 0, binding = 3) readonly buffer B { float b[]; };
layout(std430, set = 0, binding = 4) writeonly buffer Out { float y[]; };

void main() {
    uint k = gl_GlobalInvocationID.x;
    if (k >= pc.nrays) return;
    float acc = 0.0;
    for (uint j = 0u; j < pc.steps; ++j) {
        uint e = k * pc.steps + j;
        int t = idx[e];
        if (t >= 0) acc += wt[e] * x[t];
    }
    y[k] = pc.mode == 1u ? b[k] - acc : acc;
}

#version 460
// Perlin hole map (seed Eq. 5.4/5.5): H(t) = 1 where the fBm N(t·g·f) < h, else 0, with
// the optional animated two-step lookup (N read at q + N(rotated q)). The permutation,
// the 8 gradient directions and the octave weights pⁱ come from the CPU (noise.rs) as
// tables, so no GPU sin/cos/pow enters; the rest repeats noise.rs operation by operation
// under `precise` (no fused multiply-adds), leaving only division rounding to differ.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint octaves;
    uint flags;     // bit 0: animated lookup, bit 1: write the raw noise
    float grid;
    float frequency;
    float center;   // 0.5·g·f, the rotation center of the animated lookup
    float cos_a;
    float sin_a;
    float threshold;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Perm { uint perm[512]; };
// grads[2k], grads[2k+1] = cos, sin of k·π/4; weights[i] = pⁱ.
layout(std430, set = 0, binding = 1) readonly buffer Tables { float grads[16]; float weights[16]; };
layout(std430, set = 0, binding = 2) writeonly buffer Holes { float holes[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Noise { float noise_out[]; };

uint p(uint v) { return perm[v & 511u]; }

uint hash2(int x, int y) { return p(p(p(uint(x) & 255u) + (uint(y) & 255u))); }

float fade(float t) {
    precise float r = t * t * t * (t * (t * 6.0 - 15.0) + 10.0);
    return r;
}

float grad(int ix, int iy, int dx, int dy, float fx, float fy) {
    uint h = hash2(ix + dx, iy + dy) & 7u;
    precise float r = grads[2u * h] * (fx - float(dx)) + grads[2u * h + 1u] * (fy - float(dy));
    return r;
}

float noise2(float qx, float qy) {
    precise float x0 = floor(qx);
    precise float y0 = floor(qy);
    precise float fx = qx - x0;
    precise float fy = qy - y0;
    int ix = int(x0), iy = int(y0);
    precise float u = fade(fx);
    precise float v = fade(fy);
    precise float g00 = grad(ix, iy, 0, 0, fx, fy);
    precise float g10 = grad(ix, iy, 1, 0, fx, fy);
    precise float g01 = grad(ix, iy, 0, 1, fx, fy);
    precise float g11 = grad(ix, iy, 1, 1, fx, fy);
    precise float a = g00 + (g10 - g00) * u;
    precise float b = g01 + (g11 - g01) * u;
    precise float r = a + (b - a) * v;
    return r;
}

// Eq. 5.5: N(q) = Σ pⁱ·P01(2ⁱq) / max(1, o − i − 1).
float fbm(float qx, float qy) {
    precise float sum = 0.0;
    for (uint i = 0u; i < pc.octaves; ++i) {
        precise float s = float(1u << i);
        precise float n = noise2(qx * s, qy * s);
        precise float p01 = 0.5 * (n + 1.0);
        precise float term = weights[i] * p01 / max(float(pc.octaves) - float(i) - 1.0, 1.0);
        sum = sum + term;
    }
    return sum;
}

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x >= pc.width || t.y >= pc.height) return;
    precise float qx = (float(t.x) + 0.5) / float(pc.width) * pc.grid * pc.frequency;
    precise float qy = (float(t.y) + 0.5) / float(pc.height) * pc.grid * pc.frequency;
    precise float n;
    if ((pc.flags & 1u) != 0u) {
        precise float vx = qx - pc.center;
        precise float vy = qy - pc.center;
        precise float rx = pc.center + (pc.cos_a * vx - pc.sin_a * vy);
        precise float ry = pc.center + (pc.sin_a * vx + pc.cos_a * vy);
        precise float offset = fbm(rx, ry);
        n = fbm(qx + offset, qy + offset);
    } else {
        n = fbm(qx, qy);
    }
    uint idx = t.y * pc.width + t.x;
    holes[idx] = n >= pc.threshold ? 0.0 : 1.0;
    if ((pc.flags & 2u) != 0u) noise_out[idx] = n;
}

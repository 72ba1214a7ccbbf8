#version 460
// Average heterogeneity along each view ray (seed §5.4.3), as hetero::average_heterogeneity:
// h = steps⁻¹ Σ_k I (α N(u, f) + 1 − α) at the midpoints u_k of [0, s], with trilinear
// clamp-to-edge sampling of the blend volumes and of the noise mip chain, lerped between
// levels floor(f) and floor(f) + 1. Ray directions replicate Camera::ray_dir.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    vec4 eye_tan;   // camera eye, tan(fovy / 2)
    vec4 forward;
    vec4 right;
    vec4 up;
    vec4 bmin;      // world box of the volumes
    vec4 bmax;
    uvec4 dims;     // width, height, steps, noise base size
    uvec4 dims2;    // noise levels, blend size
} pc;

layout(std430, set = 0, binding = 0) readonly buffer RayLen { float ray_len[]; };
layout(std430, set = 0, binding = 1) readonly buffer Noise { float noise[]; };   // levels back to back
layout(std430, set = 0, binding = 2) readonly buffer Alpha { float alpha[]; };
layout(std430, set = 0, binding = 3) readonly buffer Freq { float freq[]; };
layout(std430, set = 0, binding = 4) readonly buffer Inten { float inten[]; };
layout(std430, set = 0, binding = 5) writeonly buffer Out { float h_out[]; };

// Volume::sample on volume `which` (0 noise, 1 α, 2 f, 3 I) of side n starting at `base`.
float sample_vol(uint which, uint base, uint n, vec3 p) {
    float fn_ = float(n);
    vec3 q = clamp(p * fn_ - vec3(0.5), vec3(0.0), vec3(fn_ - 1.0));
    vec3 b = floor(q);
    vec3 f = q - b;
    uvec3 i0 = uvec3(b);
    uint m = n - 1u;
    float acc = 0.0;
    for (uint k = 0u; k < 8u; ++k) {
        uvec3 d = uvec3(k & 1u, (k >> 1) & 1u, (k >> 2) & 1u);
        float w = (d.x == 1u ? f.x : 1.0 - f.x) * (d.y == 1u ? f.y : 1.0 - f.y) * (d.z == 1u ? f.z : 1.0 - f.z);
        uvec3 c = min(i0 + d, uvec3(m));
        uint idx = base + (c.z * n + c.y) * n + c.x;
        float v;
        if (which == 0u) v = noise[idx];
        else if (which == 1u) v = alpha[idx];
        else if (which == 2u) v = freq[idx];
        else v = inten[idx];
        acc += w * v;
    }
    return acc;
}

// Start and side of noise level l (sides halve rounding up, as Volume::half).
void level(uint l, out uint base, out uint n) {
    base = 0u;
    n = pc.dims.w;
    for (uint k = 0u; k < l; ++k) {
        base += n * n * n;
        n = (n + 1u) / 2u;
    }
}

float noise_sample(vec3 p, float f) {
    uint levels = pc.dims2.x;
    f = clamp(f, 0.0, float(levels - 1u));
    uint l0 = uint(floor(f));
    uint l1 = min(l0 + 1u, levels - 1u);
    uint b0, n0, b1, n1;
    level(l0, b0, n0);
    level(l1, b1, n1);
    float a = sample_vol(0u, b0, n0, p);
    return a + (sample_vol(0u, b1, n1, p) - a) * (f - float(l0));
}

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    uint width = pc.dims.x, height = pc.dims.y, steps = pc.dims.z;
    if (px.x >= width || px.y >= height) return;
    uint o = px.y * width + px.x;
    float t = pc.eye_tan.w;
    float aspect = float(width) / float(height);
    float x = float(px.x) + 0.5, y = float(px.y) + 0.5;
    float sx = (2.0 * x / float(width) - 1.0) * t * aspect;
    float sy = (1.0 - 2.0 * y / float(height)) * t;
    vec3 v = pc.forward.xyz + sx * pc.right.xyz + sy * pc.up.xyz;
    vec3 dir = v * (1.0 / sqrt(dot(v, v)));
    float s = ray_len[o];
    vec3 ext = pc.bmax.xyz - pc.bmin.xyz;
    uint nb = pc.dims2.y;
    float sum = 0.0;
    for (uint k = 0u; k < steps; ++k) {
        vec3 p = pc.eye_tan.xyz + dir * (s * (float(k) + 0.5) / float(steps));
        vec3 u = (p - pc.bmin.xyz) / ext;
        float a = sample_vol(1u, 0u, nb, u);
        float f = sample_vol(2u, 0u, nb, u);
        float i = sample_vol(3u, 0u, nb, u);
        sum += i * (a * noise_sample(u, f) + 1.0 - a);
    }
    h_out[o] = sum / float(steps);
}

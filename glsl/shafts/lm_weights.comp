#version 460
// Light-map transport weights, one thread per (ray k, step j) as LightTransport's
// for_weights: the light-map texel τ(x_j) (or −1 outside the map or in shadow) and
// w_kj = σt Δt ρ f V(x_j) e^(−t_j σt). Built once; T x and Tᵀ b then only read them.
layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    mat4 view_proj;   // light world → clip (w = 1)
    vec4 light_bias;  // unit direction toward the light, shadow bias
    uvec4 sizes;      // shadow map w, h, light map w, h
    uvec4 counts;     // steps, rays
    vec4 medium;      // σt, ρ, g
} pc;

struct Ray { vec4 origin_len; vec4 dir; };
layout(std430, set = 0, binding = 0) readonly buffer Rays { Ray rays[]; };
layout(std430, set = 0, binding = 1) readonly buffer Shadow { float shadow[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Idx { int idx[]; };
layout(std430, set = 0, binding = 3) writeonly buffer W { float wt[]; };

const float PI = 3.14159265358979;

vec3 to_texel(vec3 p, uint w, uint h) {
    vec3 n = (pc.view_proj * vec4(p, 1.0)).xyz;
    return vec3((n.x + 1.0) * 0.5 * float(w), (n.y + 1.0) * 0.5 * float(h), n.z);
}

void main() {
    uint steps = pc.counts.x, nrays = pc.counts.y;
    uint e = gl_GlobalInvocationID.x;
    if (e >= steps * nrays) return;
    uint k = e / steps, j = e % steps;
    Ray r = rays[k];
    float sigma_t = pc.medium.x, albedo = pc.medium.y, g = pc.medium.z;
    float dt = r.origin_len.w / float(steps);
    float d = 1.0 + g * g - 2.0 * g * dot(r.dir.xyz, pc.light_bias.xyz);
    float phase = (1.0 - g * g) / (4.0 * PI * d * sqrt(d));
    float t = (float(j) + 0.5) * dt;
    vec3 p = r.origin_len.xyz + r.dir.xyz * t;
    uint lw = pc.sizes.z, lh = pc.sizes.w;
    vec3 uv = to_texel(p, lw, lh);
    int texel = -1;
    float weight = 0.0;
    if (uv.x >= 0.0 && uv.y >= 0.0 && uv.x < float(lw) && uv.y < float(lh)) {
        // Shadow test of lit_at: outside the shadow map counts as lit.
        uint sw = pc.sizes.x, sh = pc.sizes.y;
        vec3 st = to_texel(p, sw, sh);
        float v = 1.0;
        if (st.x >= 0.0 && st.y >= 0.0 && st.x < float(sw) && st.y < float(sh)) {
            float z = shadow[uint(floor(st.y)) * sw + uint(floor(st.x))];
            if (st.z > z + pc.light_bias.w) v = 0.0;
        }
        if (v != 0.0) {
            texel = int(uint(floor(uv.y)) * lw + uint(floor(uv.x)));
            weight = sigma_t * dt * albedo * phase * v * exp(-t * sigma_t);
        }
    }
    idx[e] = texel;
    wt[e] = weight;
}

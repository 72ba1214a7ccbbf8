#version 460
// In-scattering with a light map x over the light's view (seed §5.4.2): per pixel ray,
// S = Σ_j σt Δt ρ f V(x_j) e^(−t_j σt) x[τ(x_j)] with M midpoint steps; points outside
// the light map carry no light. The same weights as lightmap.rs (CPU twin:
// LightTransport::apply over every pixel's ray).
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
layout(std430, binding = 1) readonly buffer ShadowBuf { float shadow[]; };
layout(std430, binding = 2) readonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 3) readonly buffer LightMapBuf { float lightmap[]; };
layout(std430, binding = 4) writeonly buffer OutBuf { float scatter[]; };
layout(push_constant) uniform Push { uint lm_w, lm_h, steps; } pc;

const float PI = 3.14159265358979;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= frame.size.x || p.y >= frame.size.y) return;
    uint o = p.y * frame.size.x + p.x;
    vec3 dir = shaft_ray_dir(frame, p.x, p.y);
    float s = shaft_ray_length(frame, dir, depth[o]);
    float sigma = frame.medium.x, rho = frame.medium.y, g = frame.medium.z;
    float cos_t = dot(dir, frame.light_dir.xyz);
    float dd = 1.0 + g * g - 2.0 * g * cos_t;
    float phase = (1.0 - g * g) / (4.0 * PI * dd * sqrt(dd));
    float dt = s / float(pc.steps);
    uint n = frame.size.z;
    float acc = 0.0;
    for (uint j = 0u; j < pc.steps; ++j) {
        float t = (float(j) + 0.5) * dt;
        vec3 q = frame.eye.xyz + dir * t;
        vec3 ndc = (frame.light_vp * vec4(q, 1.0)).xyz;
        vec2 uv = vec2((ndc.x + 1.0) * 0.5 * float(pc.lm_w), (ndc.y + 1.0) * 0.5 * float(pc.lm_h));
        if (!(uv.x >= 0.0 && uv.y >= 0.0 && uv.x < float(pc.lm_w) && uv.y < float(pc.lm_h))) continue;
        // Shadow test in the shadow map's own resolution (outside it: lit).
        vec3 ts = shaft_to_texel(frame, q);
        float v = 1.0;
        if (ts.x >= 0.0 && ts.y >= 0.0 && floor(ts.x) < float(n) && floor(ts.y) < float(n)) {
            v = ts.z > shadow[uint(floor(ts.y)) * n + uint(floor(ts.x))] + frame.light_dir.w ? 0.0 : 1.0;
        }
        if (v == 0.0) continue;
        uint texel = uint(uv.y) * pc.lm_w + uint(uv.x);
        acc += sigma * dt * rho * phase * v * exp(-t * sigma) * lightmap[texel];
    }
    scatter[o] = acc;
}

#version 460
// Final image: the surface, lit by the sun through the ORIGINAL shadow map and attenuated
// by the medium, plus single scattering (Eq. 5.2) = ρ·p(g, cos θ)·Lᵢ·(1 − e^(−σt s))·V̄
// with V̄ from the (possibly manipulated) scattering shadow map, tinted per pixel by the
// transfer-function color and scaled by the heterogeneity term (or, with a light map, its
// in-scattering S times Lᵢ). With a surface image (shading.w = 1: the DAG ray caster's
// pixels of the same frame, with its shadows, reflections and color bleeding) the surface
// radiance is that image's, decoded from sRGB8, for every pixel. CPU twin:
// composite::composite.
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
layout(std430, binding = 1) readonly buffer ShadowBuf { float shadow[]; };
layout(std430, binding = 2) readonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 3) readonly buffer AlbedoBuf { vec4 albedo[]; };
layout(std430, binding = 4) readonly buffer NormalBuf { vec4 normal[]; };
layout(std430, binding = 5) readonly buffer VisBuf { float vis[]; };
layout(std430, binding = 6) readonly buffer TintBuf { vec4 tint[]; };   // rgb per pixel
layout(std430, binding = 7) readonly buffer HeteroBuf { float hetero[]; };
layout(std430, binding = 8) writeonly buffer OutBuf { vec4 color[]; };
// With a light map (shading.z = 1): the in-scattering S per pixel, used instead of
// (1 − e^(−σt s))·ρ·f·V̄ (scatter_lightmap.comp).
layout(std430, binding = 9) readonly buffer LightMapScatterBuf { float lm_scatter[]; };
// The surface image: 8 words per pixel, the packed sRGB8 color first (raycast.comp's output).
layout(std430, binding = 10) readonly buffer SurfaceBuf { uint surface_px[]; };

const float PI = 3.14159265358979;

float srgb_to_linear(float c) {
    return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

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
    vec3 l = frame.light_dir.xyz;
    vec3 surface = frame.sky.rgb;
    if (frame.shading.w != 0.0) {
        uint c = surface_px[8u * o];
        surface = vec3(srgb_to_linear(float(c & 0xffu) / 255.0), srgb_to_linear(float(c >> 8 & 0xffu) / 255.0),
                       srgb_to_linear(float(c >> 16 & 0xffu) / 255.0));
    } else if (albedo[o].w > 0.0) {
        vec3 x = frame.eye.xyz + dir * s;
        vec3 n = normal[o].xyz;
        float ndl = abs(dot(n, l)); // two-sided: leaf cards and thin walls
        float v = lit(shaft_to_texel(frame, x));
        surface = albedo[o].rgb * (frame.shading.y + frame.shading.x * ndl * v);
    }
    float sigma = frame.medium.x, rho = frame.medium.y, g = frame.medium.z, le = frame.medium.w;
    float cos_t = dot(dir, l);
    float dd = 1.0 + g * g - 2.0 * g * cos_t;
    float phase = (1.0 - g * g) / (4.0 * PI * dd * sqrt(dd));
    float transmit = exp(-sigma * s);
    float scatter = frame.shading.z != 0.0 ? le * lm_scatter[o] * hetero[o]
                                           : rho * phase * le * (1.0 - transmit) * vis[o] * hetero[o];
    color[o] = vec4(surface * transmit + scatter * tint[o].rgb, 1.0);
}

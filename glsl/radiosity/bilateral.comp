#version 460
// Cross bilateral filter of the indirect irradiance guided by the G-buffer's depth and
// normal, and the composite (twins of gather::bilateral_cpu and gather::composite_pixel).
// radius = 0 and enabled = 0: composite only (filtered = input).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    uint64_t pixels_addr;
    uint64_t input_addr;
    uint64_t filtered_addr;
    uint64_t color_addr;
    vec4 light;            // xyz light color, w ambient
    vec4 background;
    uint width;
    uint height;
    uint radius;
    uint enabled;
    float sigma_s;
    float sigma_d;
    float normal_power;
    float pad0;
} P;

layout(push_constant) uniform Push { uvec4 pc; };

void main() {
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= P.width || id.y >= P.height) return;
    uint p = id.y * P.width + id.x;
    RtPixels pixels = RtPixels(P.pixels_addr);
    RtVec4s inp = RtVec4s(P.input_addr);
    RtPixel c = pixels.p[p];
    vec4 center = inp.v[p];
    vec4 f = center;
    if (P.enabled != 0u && c.hit != 0u) {
        int r = int(P.radius), w = int(P.width), h = int(P.height);
        int pi = int(id.x), pj = int(id.y);
        vec3 sum = vec3(0.0);
        float wsum = 0.0;
        for (int dj = -r; dj <= r; dj++) {
            for (int di = -r; di <= r; di++) {
                int i = pi + di, j = pj + dj;
                if (i < 0 || j < 0 || i >= w || j >= h) continue;
                uint q = uint(j * w + i);
                RtPixel s = pixels.p[q];
                if (s.hit == 0u) continue;
                float ws = exp(-float(di * di + dj * dj) / (2.0 * P.sigma_s * P.sigma_s));
                float z = (s.t - c.t) / (P.sigma_d * max(c.t, 1e-3));
                float wd = exp(-0.5 * z * z);
                float nd = dot(c.normal, s.normal);
                float wn = nd > 0.0 ? pow(nd, P.normal_power) : 0.0;
                float wt = ws * wd * wn;
                sum += inp.v[q].xyz * wt;
                wsum += wt;
            }
        }
        f = vec4(wsum > 0.0 ? sum / wsum : center.xyz, center.w);
    }
    RtVec4s(P.filtered_addr).v[p] = f;
    vec4 color = vec4(P.background.xyz, 1.0);
    if (c.hit != 0u) color = vec4(c.albedo * (P.light.xyz * c.direct + vec3(P.light.w) + f.xyz), 1.0);
    RtVec4s(P.color_addr).v[p] = color;
}

#version 460
// Gathering (twin of gather::gather_pixel): per pixel, count the VPLs of the groups that
// survive culling, then take every survivor (C ≤ S) or S stratified samples of them
// rescaled by C / S; each VPL adds radiance · cos θ_vpl · cos θ_pixel / max(d², clamp²)
// when the fused map says it sees the pixel's voxel center. Output: rgb irradiance, w = C.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "loop_guard.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    uint64_t pixels_addr;
    uint64_t vpls_addr;
    uint64_t groups_addr;
    uint64_t supers_addr;
    uint64_t maps_addr;
    uint64_t out_addr;
    uint width;
    uint height;
    uint n_vpl;
    uint n_groups;
    uint n_supers;
    uint samples;
    uint res;
    uint culling;
    float cutoff;
    float clamp2;
    float depth_bias;
    float slope_bias;
    float pab;
    uint seed_mix;
    uint64_t count_addr; // u32 VPL count written on the GPU (the VPL header), or 0: n_vpl
    uint64_t guard_addr; // the loop guard's flag (loop_guard.glsl)
} P;

layout(push_constant) uniform Push { uvec4 pc; };

RtPixel px;
RtVpls vpls;

vec3 contribution(uint k) {
    RtVpl v = vpls.v[k];
    vec3 w = px.pos - v.pos;
    float d2 = dot(w, w);
    if (d2 <= 0.0) return vec3(0.0);
    float d = sqrt(d2);
    vec3 dir = w / d;
    float cv = dot(v.normal, dir);
    float cx = -dot(px.normal, dir);
    if (cv <= 0.0 || cx <= 0.0 || d > P.cutoff) return vec3(0.0);
    vec3 q = vec3(px.voxel) + 0.5;
    if (!rt_visible(P.maps_addr, k, P.res, v.pos, q, cx, P.depth_bias, P.slope_bias, P.pab)) return vec3(0.0);
    return v.radiance * (cv * cx / max(d2, P.clamp2));
}

bool keep(RtBounds b) {
    return P.culling == 0u || !rt_culled(b, px.pos, px.normal, P.cutoff);
}

uint target(uint key, uint s, uint c) {
    return min(uint(((float(s) + vw_sample(key, s, 0u)) / float(P.samples)) * float(c)), c - 1u);
}

void gather_pixel() {
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= P.width || id.y >= P.height) return;
    uint pixel = id.y * P.width + id.x;
    px = RtPixels(P.pixels_addr).p[pixel];
    vpls = RtVpls(P.vpls_addr);
    RtVec4s outv = RtVec4s(P.out_addr);
    uint n_vpl = P.count_addr != 0ul ? min(RtUints(P.count_addr).u[0], P.n_vpl) : P.n_vpl;
    uint n_supers = (((n_vpl + 63u) / 64u) + 63u) / 64u; // groups of 64 (gather::GROUP), 64 per super
    if (px.hit == 0u || n_vpl == 0u) {
        outv.v[pixel] = vec4(0.0);
        return;
    }
    RtBoundsBuf groups = RtBoundsBuf(P.groups_addr);
    RtBoundsBuf supers = RtBoundsBuf(P.supers_addr);
    uint c = 0u;
    for (uint si = 0u; si < n_supers; si++) {
        RtBounds s = supers.b[si];
        if (!keep(s)) continue;
        for (uint gi = s.first; gi < s.first + s.count; gi++) {
            RtBounds g = groups.b[gi];
            if (keep(g)) c += g.count;
        }
    }
    vec3 e = vec3(0.0);
    if (c == 0u) {
        outv.v[pixel] = vec4(0.0);
        return;
    }
    if (c <= P.samples) {
        for (uint si = 0u; si < n_supers; si++) {
            RtBounds s = supers.b[si];
            if (!keep(s)) continue;
            for (uint gi = s.first; gi < s.first + s.count; gi++) {
                RtBounds g = groups.b[gi];
                if (!keep(g)) continue;
                for (uint k = g.first; k < g.first + g.count; k++) e += contribution(k);
            }
        }
        outv.v[pixel] = vec4(e, float(c));
        return;
    }
    uint key = pixel ^ P.seed_mix;
    uint s_i = 0u;
    uint t = target(key, 0u, c);
    uint base = 0u;
    bool done = false;
    for (uint si = 0u; si < n_supers && !done; si++) {
        RtBounds s = supers.b[si];
        if (!keep(s)) continue;
        for (uint gi = s.first; gi < s.first + s.count && !done; gi++) {
            RtBounds g = groups.b[gi];
            if (!keep(g)) continue;
            while (t < base + g.count) {
                e += contribution(g.first + (t - base));
                s_i++;
                if (s_i == P.samples) {
                    done = true;
                    break;
                }
                t = target(key, s_i, c);
            }
            base += g.count;
        }
    }
    outv.v[pixel] = vec4(e * (float(c) / float(P.samples)), float(c));
}

void main() {
    gather_pixel();
    vw_loop_guard(P.guard_addr);
}

#version 460
// Glowing particles (twins of particles::glow_pixel, spots_pixel and shade_cpu): the glow
// of every particle within `radius`, shadowed by its fused omnidirectional map, the
// particles as emissive spots along the camera ray, and the composite.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "loop_guard.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    uint64_t pixels_addr;
    uint64_t parts_addr;
    uint64_t groups_addr;
    uint64_t supers_addr;
    uint64_t maps_addr;
    uint64_t glow_addr;
    uint64_t spots_addr;
    uint64_t color_addr;
    vec4 eye;
    vec4 forward;
    vec4 right;
    vec4 up;
    vec4 light;            // xyz light color, w ambient
    vec4 background;
    uint width;
    uint height;
    uint n_parts;
    uint n_supers;
    uint res;
    uint shadows;
    uint64_t guard_addr;   // the loop guard's flag (loop_guard.glsl)
    float tan_half;
    float aspect;
    float radius;
    float clamp2;
    float depth_bias;
    float slope_bias;
    float pab;
    float spot_radius;
    float spot_intensity;
    float pad2;
    float pad3;
    float pad4;
} P;

layout(push_constant) uniform Push { uvec4 pc; };

bool ray_culled(RtBounds b, vec3 eye, vec3 dir, float t_max, float reach) {
    vec3 oc = b.center - eye;
    float tc = dot(oc, dir);
    float r = b.radius + reach;
    vec3 off = oc - dir * tc;
    float dist2 = dot(off, off);
    return dist2 > r * r || tc + r < 0.0 || tc - r > t_max;
}

void shade_pixel() {
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= P.width || id.y >= P.height) return;
    uint p = id.y * P.width + id.x;
    RtPixel px = RtPixels(P.pixels_addr).p[p];
    RtVpls parts = RtVpls(P.parts_addr);
    RtBoundsBuf groups = RtBoundsBuf(P.groups_addr);
    RtBoundsBuf supers = RtBoundsBuf(P.supers_addr);
    vec3 glow = vec3(0.0);
    if (px.hit != 0u) {
        float r2 = P.radius * P.radius;
        vec3 q = vec3(px.voxel) + 0.5;
        for (uint si = 0u; si < P.n_supers; si++) {
            RtBounds s = supers.b[si];
            if (rt_culled(s, px.pos, px.normal, P.radius)) continue;
            for (uint gi = s.first; gi < s.first + s.count; gi++) {
                RtBounds g = groups.b[gi];
                if (rt_culled(g, px.pos, px.normal, P.radius)) continue;
                for (uint k = g.first; k < g.first + g.count; k++) {
                    RtVpl v = parts.v[k];
                    vec3 w = px.pos - v.pos;
                    float d2 = dot(w, w);
                    if (d2 >= r2 || d2 <= 0.0) continue;
                    float cx = -dot(px.normal, w / sqrt(d2));
                    if (cx <= 0.0) continue;
                    if (P.shadows != 0u &&
                        !rt_visible(P.maps_addr, k, P.res, v.pos, q, cx, P.depth_bias, P.slope_bias, P.pab))
                        continue;
                    float f = 1.0 - d2 / r2;
                    glow += v.radiance * (cx * f * f / max(d2, P.clamp2));
                }
            }
        }
    }
    vec3 spots = vec3(0.0);
    if (P.spot_radius > 0.0 && P.spot_intensity > 0.0) {
        vec3 dir = rt_camera_dir(id, P.width, P.height, P.tan_half, P.aspect, P.forward.xyz, P.right.xyz, P.up.xyz);
        vec3 eye = P.eye.xyz;
        float t_max = px.hit != 0u ? px.t : uintBitsToFloat(0x7f800000u);
        float sr2 = P.spot_radius * P.spot_radius;
        for (uint si = 0u; si < P.n_supers; si++) {
            RtBounds s = supers.b[si];
            if (ray_culled(s, eye, dir, t_max, P.spot_radius)) continue;
            for (uint gi = s.first; gi < s.first + s.count; gi++) {
                RtBounds g = groups.b[gi];
                if (ray_culled(g, eye, dir, t_max, P.spot_radius)) continue;
                for (uint k = g.first; k < g.first + g.count; k++) {
                    RtVpl v = parts.v[k];
                    vec3 oc = v.pos - eye;
                    float tc = dot(oc, dir);
                    if (tc <= 0.0 || tc >= t_max) continue;
                    vec3 off = oc - dir * tc;
                    float dist2 = dot(off, off);
                    if (dist2 < sr2) spots += v.radiance * (P.spot_intensity * (1.0 - dist2 / sr2));
                }
            }
        }
    }
    vec3 base = P.background.xyz;
    if (px.hit != 0u) base = px.albedo * (P.light.xyz * px.direct + vec3(P.light.w) + glow);
    RtVec4s(P.glow_addr).v[p] = vec4(glow, 0.0);
    RtVec4s(P.spots_addr).v[p] = vec4(spots, 0.0);
    RtVec4s(P.color_addr).v[p] = vec4(base + spots, 1.0);
}

void main() {
    shade_pixel();
    vw_loop_guard(P.guard_addr);
}

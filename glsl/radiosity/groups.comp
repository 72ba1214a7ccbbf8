#version 460
// Bounds of the two-level view grouping (twins of gather::group_bounds / super_bounds):
// pc.x = 0: one thread per group of 64 consecutive views; 1: one thread per super-group of
// 64 consecutive groups.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x = 64) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    uint64_t views_addr;
    uint64_t groups_addr;
    uint64_t supers_addr;
    uint n_views;       // the view count, or its upper bound when count_addr is set
    uint n_groups;
    uint n_supers;
    uint pad0;
    uint64_t count_addr; // u32 view count written on the GPU (the VPL header), or 0
} P;

layout(push_constant) uniform Push { uvec4 pc; };

const uint GROUP = 64u;
const float BIG = 3.40282347e38;

RtBounds rt_bounds(vec3 c, float r, uint first, uint count, uint views) {
    RtBounds b;
    b.center = c;
    b.radius = r;
    b.axis = vec3(1.0, 0.0, 0.0);
    b.psi = RT_PI;
    b.first = first;
    b.count = count;
    b.views = views;
    b.hemi = 0u;
    b.plane = 0.0;
    b.spread = 0.0;
    b.pad0 = 0u;
    b.pad1 = 0u;
    return b;
}

void main() {
    uint id = gl_GlobalInvocationID.x;
    uint n_views = P.count_addr != 0ul ? min(RtUints(P.count_addr).u[0], P.n_views) : P.n_views;
    uint n_groups = (n_views + GROUP - 1u) / GROUP;
    uint n_supers = (n_groups + GROUP - 1u) / GROUP;
    if (pc.x == 0u) {
        if (id >= n_groups) return;
        RtVpls views = RtVpls(P.views_addr);
        uint first = id * GROUP;
        uint count = min(GROUP, n_views - first);
        vec3 lo = vec3(BIG), hi = vec3(-BIG), nsum = vec3(0.0);
        float phi = 0.0;
        for (uint k = first; k < first + count; k++) {
            RtVpl v = views.v[k];
            lo = min(lo, v.pos);
            hi = max(hi, v.pos);
            nsum += v.normal;
            phi = max(phi, v.phi);
        }
        vec3 c = (lo + hi) * 0.5;
        float r = 0.0;
        for (uint k = first; k < first + count; k++) r = max(r, length(views.v[k].pos - c));
        float len = length(nsum);
        RtBounds b = rt_bounds(c, r, first, count, count);
        if (len > 1e-3 * float(count)) {
            vec3 a = nsum / len;
            float theta = 0.0;
            float plane = BIG;
            for (uint k = first; k < first + count; k++) {
                RtVpl v = views.v[k];
                theta = max(theta, acos(clamp(dot(a, v.normal), -1.0, 1.0)));
                plane = min(plane, dot(a, v.pos));
            }
            b.axis = a;
            b.psi = min(theta + phi, RT_PI);
            b.hemi = phi <= 1.57079632679489661923 ? 1u : 0u;
            b.plane = plane;
            b.spread = 2.0 * sin(0.5 * theta);
        }
        RtBoundsBuf(P.groups_addr).b[id] = b;
    } else {
        if (id >= n_supers) return;
        RtBoundsBuf groups = RtBoundsBuf(P.groups_addr);
        uint first = id * GROUP;
        uint count = min(GROUP, n_groups - first);
        vec3 lo = vec3(BIG), hi = vec3(-BIG), nsum = vec3(0.0);
        uint views = 0u;
        bool open = false, hemi = true;
        for (uint k = first; k < first + count; k++) {
            RtBounds g = groups.b[k];
            lo = min(lo, g.center - g.radius);
            hi = max(hi, g.center + g.radius);
            nsum += g.axis * float(g.views);
            open = open || g.psi >= RT_PI;
            hemi = hemi && g.hemi != 0u;
            views += g.views;
        }
        vec3 c = (lo + hi) * 0.5;
        float r = 0.0;
        for (uint k = first; k < first + count; k++) {
            RtBounds g = groups.b[k];
            r = max(r, length(g.center - c) + g.radius);
        }
        float len = length(nsum);
        RtBounds b = rt_bounds(c, r, first, count, views);
        if (!open && len > 1e-3 * float(views)) {
            vec3 a = nsum / len;
            float psi = 0.0, theta = 0.0;
            for (uint k = first; k < first + count; k++) {
                RtBounds g = groups.b[k];
                float angle = acos(clamp(dot(a, g.axis), -1.0, 1.0));
                psi = max(psi, angle + g.psi);
                theta = max(theta, angle + 2.0 * asin(min(0.5 * g.spread, 1.0)));
            }
            b.axis = a;
            b.psi = min(psi, RT_PI);
            if (hemi && theta < RT_PI) {
                float plane = BIG;
                for (uint k = first; k < first + count; k++) {
                    RtBounds g = groups.b[k];
                    plane = min(plane, dot(a, g.center) - g.radius);
                }
                b.hemi = 1u;
                b.plane = plane;
                b.spread = 2.0 * sin(0.5 * theta);
            }
        }
        RtBoundsBuf(P.supers_addr).b[id] = b;
    }
}

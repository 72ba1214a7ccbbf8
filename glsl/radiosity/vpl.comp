#version 460
// VPL generation (twin of vpl::trace_slot): one thread per light-ray slot traces the light
// ray into the DAG and up to `bounces - 1` cosine-weighted bounces, writing its VPLs to the
// fixed slots slot·bounces + b and their number to counts[slot]. vpl_scan.comp compacts
// them in slot order.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "loop_guard.glsl"

layout(local_size_x = 64) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    RtDag dag;
    uint64_t slots_addr;   // RtVpl[n_slots · bounces]
    uint64_t counts_addr;  // uint[n_slots]
    uint64_t offsets_addr;
    uint64_t blocks_addr;
    uint64_t out_addr;
    uint64_t header_addr;
    uint64_t guard_addr;   // the loop guard's flag (loop_guard.glsl)
    vec4 corner;           // w = 1: a spot at xyz (see vpl::LightFrame)
    vec4 du;               // w: a spot's cos α
    vec4 dv;
    vec4 dir;              // w: largest position (below 2^levels)
    vec4 flux;             // xyz radiance before albedo, w push-off
    uint side;
    uint tiles_x;
    uint n_slots;
    uint bounces;
    uint seed_mix;
    uint capacity;
    uint n_blocks;
    uint pad1;
} P;

layout(push_constant) uniform Push { uvec4 pc; };

void trace_slot() {
    uint slot = gl_GlobalInvocationID.x;
    if (slot >= P.n_slots) return;
    RtUints counts = RtUints(P.counts_addr);
    RtVpls slots = RtVpls(P.slots_addr);
    uint tile = slot >> 6u, w = slot & 63u;
    uint i = (tile % P.tiles_x) * 8u + (w & 7u);
    uint j = (tile / P.tiles_x) * 8u + (w >> 3u);
    uint n_out = 0u;
    if (i < P.side && j < P.side) {
        uint key = slot ^ P.seed_mix;
        float ju = vw_sample(key, 0u, 0u);
        float jv = vw_sample(key, 0u, 1u);
        // vpl::light_ray: parallel rays from a grid (a sun), or a spot's cone sampled
        // uniformly in solid angle.
        vec3 o = P.corner.xyz + P.du.xyz * (float(i) + ju) + P.dv.xyz * (float(j) + jv);
        vec3 d = P.dir.xyz;
        if (P.corner.w != 0.0) {
            float u = (float(i) + ju) / float(P.side);
            float v = (float(j) + jv) / float(P.side);
            float c = 1.0 - u * (1.0 - P.du.w);
            float s = sqrt(max(1.0 - c * c, 0.0));
            float az = 6.28318530717958647692 * v;
            o = P.corner.xyz;
            d = P.dir.xyz * c + P.du.xyz * (s * cos(az)) + P.dv.xyz * (s * sin(az));
        }
        vec3 radiance = P.flux.xyz;
        for (uint b = 0u; b < P.bounces; b++) {
            VwHit h = rt_trace(P.dag, o, d);
            if (!h.found) break;
            vec3 albedo, n;
            rt_surface(P.dag, h.index, albedo, n);
            if (dot(n, -d) <= 0.0) break;
            radiance *= albedo;
            if (max(max(radiance.x, radiance.y), radiance.z) <= 0.0) break;
            vec3 x = o + d * h.t;
            RtVpl v;
            v.pos = clamp(x + n * P.flux.w, vec3(0.0), vec3(P.dir.w));
            v.phi = 1.57079632679489661923;
            v.normal = n;
            v.ray = slot;
            v.radiance = radiance;
            v.bounce = b;
            v.voxel = h.coords;
            v.pad = 0u;
            slots.v[slot * P.bounces + b] = v;
            n_out++;
            o = o + d * (h.t - 1e-3);
            d = vw_cosine_dir(n, vw_sample(key, b + 1u, 0u), vw_sample(key, b + 1u, 1u));
        }
    }
    counts.u[slot] = n_out;
}

void main() {
    trace_slot();
    vw_loop_guard(P.guard_addr);
}

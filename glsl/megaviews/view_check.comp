#version 460
// The GPU twin of ViewTree::check (src/passes/megaviews/view_tree.rs) for views the GPU made
// in the same submission (VPLs): records of `stride` words (position xyz, φ, direction xyz)
// become checked VwViews bit-identical to the CPU's, every comparison on the float bits so
// that no device's denormal flushing matters. Bad records are reported as the CPU reports
// them (the lowest index failing check_views, else the lowest index outside the grid) and
// written as a view at the grid origin, so the build that follows stays well formed; the
// host turns the report into the CPU's error after the submission.
#extension GL_GOOGLE_include_directive : require
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

layout(buffer_reference, std430, buffer_reference_align = 4) buffer VwCheckU32 { uint v[]; };

layout(push_constant) uniform Push {
    uint64_t records;
    uint64_t count;   // u32: the record count (at most `capacity` are read)
    uint64_t views;   // VwView[capacity]: the checked views
    uint64_t errors;  // u32[2], ~0 before: min(index << 3 | reason) of check_views, min index outside
    uint capacity;
    uint stride;      // words per record
    uint levels;
    float phi;        // every record's φ
    float cos_phi;    // cos φ as the host computes it (View::cos_phi)
    uint pad;
} pc;

const uint SNAP_BITS = 0x35800000u;           // 2^-20: view_tree::SNAP
const uint TINY_DIRECTION_BITS = 0x21800000u; // 2^-60: view_tree::TINY_DIRECTION

bool finite_bits(uint b) {
    return (b & 0x7f800000u) != 0x7f800000u;
}

// |c| < t (bits) → +0, else c.
float snap_bits(uint b, uint t) {
    return (b & 0x7fffffffu) < t ? 0.0 : uintBitsToFloat(b);
}

// 0 ≤ c < 2^levels on the bits: −0 counts as 0, like the CPU's range test.
bool inside_bits(uint b, uint size_bits) {
    return (b & 0x7fffffffu) == 0u || ((b & 0x80000000u) == 0u && b < size_bits);
}

void main() {
    uint i = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 256u + gl_LocalInvocationID.x;
    uint n = min(VwCheckU32(pc.count).v[0], pc.capacity);
    if (i >= n) {
        return;
    }
    VwCheckU32 rec = VwCheckU32(pc.records);
    uint at = i * pc.stride;
    uvec3 pb = uvec3(rec.v[at], rec.v[at + 1u], rec.v[at + 2u]);
    uint phib = rec.v[at + 3u];
    uvec3 db = uvec3(rec.v[at + 4u], rec.v[at + 5u], rec.v[at + 6u]);

    // The CPU's order: position, direction, field of view, length.
    uint reason = 0u;
    if (!(finite_bits(pb.x) && finite_bits(pb.y) && finite_bits(pb.z))) {
        reason = 1u;
    } else if (!(finite_bits(db.x) && finite_bits(db.y) && finite_bits(db.z))) {
        reason = 2u;
    } else if (phib != floatBitsToUint(pc.phi)) {
        reason = 3u;
    }
    precise vec3 d = vec3(snap_bits(db.x, TINY_DIRECTION_BITS), snap_bits(db.y, TINY_DIRECTION_BITS),
                          snap_bits(db.z, TINY_DIRECTION_BITS));
    precise float len2 = d.x * d.x + d.y * d.y + d.z * d.z;
    float r = vw_recip_rn(vw_sqrt_rn(len2));
    uint rb = floatBitsToUint(r);
    if (reason == 0u && !(rb != 0u && rb < 0x7f800000u)) {
        reason = 4u;
    }
    uint size_bits = floatBitsToUint(float(1u << pc.levels));
    bool outside = reason != 1u &&
                   !(inside_bits(pb.x, size_bits) && inside_bits(pb.y, size_bits) && inside_bits(pb.z, size_bits));
    VwCheckU32 errors = VwCheckU32(pc.errors);
    if (reason != 0u) {
        atomicMin(errors.v[0], (i << 3u) | reason);
    }
    if (outside) {
        atomicMin(errors.v[1], i);
    }
    VwView v;
    if (reason != 0u || outside) {
        v.pos_cos_phi = vec4(0.0, 0.0, 0.0, pc.cos_phi);
        v.dir_phi = vec4(0.0, 0.0, 1.0, pc.phi);
    } else {
        precise vec3 u = vec3(d.x * r, d.y * r, d.z * r);
        v.pos_cos_phi = vec4(snap_bits(pb.x, SNAP_BITS), snap_bits(pb.y, SNAP_BITS), snap_bits(pb.z, SNAP_BITS),
                             pc.cos_phi);
        v.dir_phi = vec4(snap_bits(floatBitsToUint(u.x), SNAP_BITS), snap_bits(floatBitsToUint(u.y), SNAP_BITS),
                         snap_bits(floatBitsToUint(u.z), SNAP_BITS), pc.phi);
    }
    VwViews(pc.views).v[i] = v;
}

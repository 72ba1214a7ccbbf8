#version 460
// Primary rays through an encoded DAG: one thread per pixel, the DESIGN.md §2 camera in grid
// space, depth-first descent in k ^ octant child order, the level-of-detail stop and nearest
// hit of src/dag/trace.rs (its CPU reference), attributes fetched by the summed offsets.
#extension GL_GOOGLE_include_directive : require
#include "dag_attributes.glsl"
#include "shading.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    uint64_t header_addr;
    uint64_t words_addr;
    uint64_t out_addr;     // 8 u32 per pixel: color, x, y, z, level, index lo, index hi, t bits
    uint levels;
    uint flags;            // encode options (bit 0: implicit first offset)
    VwAttr color;
    VwAttr normal;
    vec4 eye;
    vec4 forward;
    vec4 right;
    vec4 up;
    vec4 light;            // xyz unit direction to the light, w ambient
    vec4 background;
    uint width;
    uint height;
    float tan_half;
    float aspect;
    float pixel_size;
    float lod_pixels;
    uint pad0;
    uint pad1;
} P;

layout(buffer_reference, std430, buffer_reference_align = 4) writeonly buffer VwOut { uint o[]; };

void slab(vec3 o, vec3 inv, vec3 lo, vec3 hi, out float tin, out float tout) {
    vec3 t0 = (lo - o) * inv;
    vec3 t1 = (hi - o) * inv;
    vec3 mn = min(t0, t1);
    vec3 mx = max(t0, t1);
    tin = max(max(mn.x, mn.y), mn.z);
    tout = min(min(mx.x, mx.y), mx.z);
}

float safe(float d) { return abs(d) < 1e-20 ? (d < 0.0 ? -1e-20 : 1e-20) : d; }

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= P.width || px.y >= P.height) return;
    float sx = (2.0 * (float(px.x) + 0.5) / float(P.width) - 1.0) * P.tan_half * P.aspect;
    float sy = (1.0 - 2.0 * (float(px.y) + 0.5) / float(P.height)) * P.tan_half;
    vec3 dir = normalize(P.forward.xyz + sx * P.right.xyz + sy * P.up.xyz);
    vec3 o = P.eye.xyz;
    vec3 inv = vec3(1.0) / vec3(safe(dir.x), safe(dir.y), safe(dir.z));
    uint octant = uint(dir.x < 0.0) | (uint(dir.y < 0.0) << 1u) | (uint(dir.z < 0.0) << 2u);

    VwWords header = VwWords(P.header_addr);
    VwWords words = VwWords(P.words_addr);
    bool implicit_first = (P.flags & 1u) != 0u;
    uint L = P.levels;

    // Explicit stack of the recursive CPU traversal: per depth the node, its coordinates,
    // attribute index and the next child slot.
    uint s_node[18];
    uvec3 s_coords[18];
    uint64_t s_index[18];
    uint s_next[18];

    bool hit = false;
    uint hit_level = 0u;
    uvec3 hit_coords = uvec3(0u);
    uint64_t hit_index = 0ul;
    float hit_t = 0.0;

    float side = float(1u << L);
    float t0, t1;
    slab(o, inv, vec3(0.0), vec3(side), t0, t1);
    if (t0 <= t1 && t1 >= 0.0) {
        float th = max(t0, 0.0);
        if (P.lod_pixels > 0.0 && side < P.lod_pixels * P.pixel_size * th) {
            hit = true;
            hit_t = th;
        } else {
            int d = 0;
            s_node[0] = 0u;
            s_coords[0] = uvec3(0u);
            s_index[0] = 0ul;
            s_next[0] = 0u;
            while (d >= 0 && !hit) {
                uint du = uint(d);
                if (s_next[du] == 8u) {
                    d--;
                    continue;
                }
                uint k = s_next[du] ^ octant;
                s_next[du]++;
                uint child;
                uint64_t off;
                VwLevel lv = vw_level(header, du);
                if (!vw_child(words, lv, implicit_first, s_node[du], k, child, off)) continue;
                uvec3 c = s_coords[du] * 2u + uvec3(k & 1u, (k >> 1u) & 1u, (k >> 2u) & 1u);
                float half_size = float(1u << (L - du - 1u));
                vec3 lo = vec3(c) * half_size;
                slab(o, inv, lo, lo + vec3(half_size), t0, t1);
                if (t0 > t1 || t1 < 0.0) continue;
                float th = max(t0, 0.0);
                uint64_t index = s_index[du] + off;
                if (du + 1u == L || (P.lod_pixels > 0.0 && half_size < P.lod_pixels * P.pixel_size * th)) {
                    hit = true;
                    hit_level = du + 1u;
                    hit_coords = c;
                    hit_index = index;
                    hit_t = th;
                    break;
                }
                d++;
                s_node[du + 1u] = child;
                s_coords[du + 1u] = c;
                s_index[du + 1u] = index;
                s_next[du + 1u] = 0u;
            }
        }
    }

    VwOut out_buf = VwOut(P.out_addr);
    uint at = 8u * (px.y * P.width + px.x);
    if (!hit) {
        out_buf.o[at + 0u] = vw_pack_srgb8(P.background.xyz);
        for (uint i = 1u; i < 7u; i++) out_buf.o[at + i] = 0xffffffffu;
        out_buf.o[at + 7u] = floatBitsToUint(-1.0);
        return;
    }
    vec3 albedo = vw_unpack_color(vw_attr_get(P.color, hit_index));
    vec3 n = vw_unpack_normal(vw_attr_get(P.normal, hit_index));
    float light = min(P.light.w + max(dot(n, P.light.xyz), 0.0), 1.0);
    out_buf.o[at + 0u] = vw_pack_srgb8(albedo * light);
    out_buf.o[at + 1u] = hit_coords.x;
    out_buf.o[at + 2u] = hit_coords.y;
    out_buf.o[at + 3u] = hit_coords.z;
    out_buf.o[at + 4u] = hit_level;
    out_buf.o[at + 5u] = uint(hit_index);
    out_buf.o[at + 6u] = uint(hit_index >> 32u);
    out_buf.o[at + 7u] = floatBitsToUint(hit_t);
}

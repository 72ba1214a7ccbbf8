#version 460
// Ray casting of an encoded DAG: one thread per pixel, the DESIGN.md §2 camera in grid space,
// depth-first descent in k ^ octant child order, the level-of-detail stop and nearest hit of
// src/dag/trace.rs (its CPU reference), attributes fetched by the summed offsets; then hard
// shadows, single-bounce color bleeding and one mirror bounce, as Dag::shade does.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 8, local_size_y = 8) in;
// 0: an encoded DAG (src/dag/encode.rs) with separate attribute arrays; 1: the colored DAG
// baseline (src/dag/cdag.rs) and 2: the plain SVO (src/dag/svo_layout.rs), attributes in
// the nodes.
layout(constant_id = 0) const uint LAYOUT = 0u;
// The encoded layout's option bits (EncodeOptions::bits, equal to the header's flags): one
// pipeline per encoding, each with the reads it does not need folded away.
layout(constant_id = 1) const uint OPTIONS = 0u;
// Bit 0: the geometry words are read through the texel buffers below (when they fit
// maxTexelBufferElements), else through buffer references; bit 1 + s: the same for
// attribute slot s (0 color, 1 normal, 2 reflectance).
layout(constant_id = 2) const uint TEXEL = 0u;
// The attribute kinds (VwAttr mode low bytes) of color | normal << 2 | reflectance << 4.
layout(constant_id = 3) const uint ATTR_KINDS = 0u;
// R32_UINT views of the geometry words and the attribute arrays (used where TEXEL says).
layout(set = 0, binding = 1) uniform usamplerBuffer dag_words;
layout(set = 0, binding = 2) uniform usamplerBuffer color_words;
layout(set = 0, binding = 3) uniform usamplerBuffer normal_words;
layout(set = 0, binding = 4) uniform usamplerBuffer reflect_words;
#define VW_TEXEL_WORDS ((TEXEL & 1u) != 0u)
#define VW_WORD(words, i) (VW_TEXEL_WORDS ? texelFetch(dag_words, int(i)).x : (words).w[i])
// `slot` is a constant at every call, so each read folds to one source. Texel pairs are two
// word fetches (faster on lavapipe than one two-channel fetch).
#define VW_AWORD(a, slot, i)                                                                    \
    ((TEXEL & (2u << (slot))) == 0u ? VwWords((a).addr).w[i]                                     \
     : (slot) == 0u                 ? texelFetch(color_words, int(i)).x                          \
     : (slot) == 1u                 ? texelFetch(normal_words, int(i)).x                         \
                                    : texelFetch(reflect_words, int(i)).x)
#define VW_APAIR(a, slot, i)                                                                    \
    ((TEXEL & (2u << (slot))) == 0u ? unpackUint2x32(VwPairs((a).addr).p[i])                     \
     : uvec2(VW_AWORD(a, slot, 2u * (i)), VW_AWORD(a, slot, 2u * (i) + 1u)))
#include "dag_attributes.glsl"
#define VW_TRACE_LAYOUT LAYOUT
#define VW_LEVEL(d) P.level[d]


// A uniform block: CPU back ends (lavapipe) read it as uniform values, not per-lane loads.
// Its std140 offsets equal the std430 ones of the Rust struct (every member is aligned).
layout(std140, set = 0, binding = 0) uniform Params {
    uint64_t header_addr;
    uint64_t words_addr;
    uint64_t out_addr;     // 8 u32 per pixel: color, x, y, z, level, index lo, index hi, t bits
    uint levels;
    uint flags;            // encode options (the pipeline is specialized on them: OPTIONS)
    VwAttr color;
    VwAttr normal;
    VwAttr reflect;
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
    uint shadows;
    uint reflections;
    uint gi_samples;
    uint pad0;
    uint64_t guard;        // the loop guard's flag (loop_guard.glsl)
    uint64_t gi_addr;      // 3 floats per pixel: the sum of the earlier dispatches' samples
    uint pad1;
    uint pad2;
    uvec4 level[18];       // the level table (GpuDag::level_table), read as VW_LEVEL
} P;

// This dispatch's color-bleeding samples: gi_first .. gi_first + gi_count. Pushed per
// dispatch, so one parameter block and descriptor set serve every chunk.
layout(push_constant) uniform Chunk {
    uint gi_first;
    uint gi_count;
} C;

#include "dag_trace.glsl"
#include "shading.glsl"
#include "hash.glsl"
#include "loop_guard.glsl"

layout(buffer_reference, std430, buffer_reference_align = 4) writeonly buffer VwOut { uint o[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer VwGiSum { float v[]; };

VwHit trace(vec3 o, vec3 dir, float pixel_size, float lod_pixels) {
    return vw_trace(P.header_addr, P.words_addr, P.levels, OPTIONS, o, dir, pixel_size, lod_pixels, true);
}

bool occluded(vec3 o, vec3 dir) { return vw_trace(P.header_addr, P.words_addr, P.levels, OPTIONS, o, dir, 0.0, 0.0, false).found; }

vec3 exit_point(vec3 o, vec3 dir, VwHit h) {
    float size = float(1u << (P.levels - h.level));
    return o + dir * (h.t - 1e-3 * size);
}

// N·L, zeroed by a full-resolution shadow ray when shadows are on.
float direct(vec3 p, vec3 n) {
    float d = max(dot(n, P.light.xyz), 0.0);
    if (d > 0.0 && P.shadows != 0u && occluded(p, P.light.xyz)) return 0.0;
    return d;
}

// Twin of trace::hemisphere.
vec3 hemisphere(vec3 n, uint pixel, uint s, uint count) {
    return vw_cosine_dir(n, (float(s) + vw_sample(pixel, s, 0u)) / float(count), vw_sample(pixel, s, 1u));
}

void surface(VwHit h, out vec3 albedo, out vec3 n, out float refl) {
    if (LAYOUT != 0u) {
        VwWords words = VwWords(P.words_addr);
        // CDAG: mask first (colors at +1); SVO: mask and first child first (+2).
        uint skip = h.level == P.levels ? 0u : (LAYOUT == 1u ? 1u : 2u);
        uint a = P.level[h.level].x + h.node + skip;
        albedo = vw_unpack_color(VW_WORD(words, a));
        n = vw_unpack_normal(VW_WORD(words, a + 1u));
        refl = 0.0;
        return;
    }
    albedo = vw_unpack_color(vw_attr_get_kind(P.color, ATTR_KINDS & 3u, 0u, h.index));
    n = vw_unpack_normal(vw_attr_get_kind(P.normal, (ATTR_KINDS >> 2u) & 3u, 1u, h.index));
    refl = P.reflections != 0u ? float(vw_attr_get_kind(P.reflect, (ATTR_KINDS >> 4u) & 3u, 2u, h.index)) / 255.0 : 0.0;
}

// The samples of color bleeding may be split over several dispatches (lavapipe's loop limit:
// loop_guard.glsl); each one continues the previous one's sum in the same order, so the result
// does not depend on the split. Only the last one writes the pixel.
void shade_pixel() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= P.width || px.y >= P.height) return;
    uint pixel = px.y * P.width + px.x;
    bool last = C.gi_first + C.gi_count >= P.gi_samples;
    float sx = (2.0 * (float(px.x) + 0.5) / float(P.width) - 1.0) * P.tan_half * P.aspect;
    float sy = (1.0 - 2.0 * (float(px.y) + 0.5) / float(P.height)) * P.tan_half;
    vec3 dir = normalize(P.forward.xyz + sx * P.right.xyz + sy * P.up.xyz);
    vec3 o = P.eye.xyz;

    VwHit h = trace(o, dir, P.pixel_size, P.lod_pixels);
    VwOut out_buf = VwOut(P.out_addr);
    uint at = 8u * pixel;
    if (!h.found) {
        if (last) {
            out_buf.o[at + 0u] = vw_pack_srgb8(P.background.xyz);
            for (uint i = 1u; i < 7u; i++) out_buf.o[at + i] = 0xffffffffu;
            out_buf.o[at + 7u] = floatBitsToUint(-1.0);
        }
        return;
    }
    vec3 albedo, n;
    float refl;
    surface(h, albedo, n, refl);
    vec3 p = exit_point(o, dir, h);
    vec3 gi = vec3(0.0);
    if (P.gi_samples > 0u) {
        VwGiSum sum = VwGiSum(P.gi_addr);
        if (C.gi_first > 0u) {
            gi = vec3(sum.v[3u * pixel], sum.v[3u * pixel + 1u], sum.v[3u * pixel + 2u]);
        }
        for (uint s = C.gi_first; s < C.gi_first + C.gi_count; s++) {
            vec3 d = hemisphere(n, pixel, s, P.gi_samples);
            VwHit h2 = trace(p, d, 0.0, 0.0);
            if (h2.found) {
                vec3 a2, n2;
                float r2;
                surface(h2, a2, n2, r2);
                gi += a2 * direct(exit_point(p, d, h2), n2);
            }
        }
        if (!last) {
            sum.v[3u * pixel] = gi.x;
            sum.v[3u * pixel + 1u] = gi.y;
            sum.v[3u * pixel + 2u] = gi.z;
            return;
        }
    }
    vec3 color = albedo * min(P.light.w + direct(p, n), 1.0);
    if (P.gi_samples > 0u) {
        color += albedo * (gi / float(P.gi_samples));
    }
    if (P.reflections != 0u && refl > 0.0) {
        vec3 rd = dir - 2.0 * dot(dir, n) * n;
        VwHit h3 = trace(p, rd, 0.0, 0.0);
        vec3 rc = P.background.xyz;
        if (h3.found) {
            vec3 a3, n3;
            float r3;
            surface(h3, a3, n3, r3);
            rc = a3 * min(P.light.w + direct(exit_point(p, rd, h3), n3), 1.0);
        }
        color = color * (1.0 - refl) + rc * refl;
    }
    out_buf.o[at + 0u] = vw_pack_srgb8(color);
    out_buf.o[at + 1u] = h.coords.x;
    out_buf.o[at + 2u] = h.coords.y;
    out_buf.o[at + 3u] = h.coords.z;
    out_buf.o[at + 4u] = h.level;
    out_buf.o[at + 5u] = uint(h.index);
    out_buf.o[at + 6u] = uint(h.index >> 32u);
    out_buf.o[at + 7u] = floatBitsToUint(h.t);
}

void main() {
    shade_pixel();
    vw_loop_guard(P.guard);
}

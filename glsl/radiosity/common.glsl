// Shared by the radiosity and particle passes (src/passes/radiosity): the structs of
// src/passes/radiosity/{vpl,gather}.rs, the DAG ray descent of glsl/include/dag_trace.glsl
// without level of detail (for the plain-attribute encoded DAG of GiScene) with its sampling
// twins, and twins of the CPU helpers paraboloid::direction_to_pixel, gather::culled and
// gather::visible. Everything is in grid units.
#ifndef VW_RADIOSITY_COMMON_GLSL
#define VW_RADIOSITY_COMMON_GLSL

#extension GL_GOOGLE_include_directive : require
#include "dag_attributes.glsl"
#include "dag_trace.glsl"
#include "shading.glsl"
#include "hash.glsl"
#include "portable.glsl"

const float RT_PI = 3.14159265358979323846;

// GiScene: geometry (header + words of src/dag/encode.rs) and plain attribute arrays.
struct RtDag {
    uint64_t header;
    uint64_t words;
    uint levels;
    uint flags;
    VwAttr color;
    VwAttr normal;
};

// vpl::Vpl (64 bytes): a view (pos, phi, normal) and its radiance.
struct RtVpl {
    vec3 pos;
    float phi;
    vec3 normal;
    uint ray;
    vec3 radiance;
    uint bounce;
    uvec3 voxel;
    uint pad;
};

// gather::GPixel (64 bytes).
struct RtPixel {
    vec3 pos;
    float t;
    vec3 normal;
    float direct;
    vec3 albedo;
    uint hit;
    uvec3 voxel;
    uint pad;
};

// gather::Bounds (64 bytes).
struct RtBounds {
    vec3 center;
    float radius;
    vec3 axis;
    float psi;
    uint first;
    uint count;
    uint views;
    uint hemi;
    float plane;
    float spread;
    uint pad0;
    uint pad1;
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer RtVpls { RtVpl v[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer RtPixels { RtPixel p[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer RtBoundsBuf { RtBounds b[]; };
layout(buffer_reference, std430, buffer_reference_align = 16) buffer RtVec4s { vec4 v[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) buffer RtUints { uint u[]; };
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer RtFloat { float f; };

// Dag::trace(o, dir, _, 0): the nearest leaf voxel (the ray caster's descent).
VwHit rt_trace(RtDag g, vec3 o, vec3 dir) { return vw_trace(g.header, g.words, g.levels, g.flags, o, dir, 0.0, 0.0, true); }

// The same hit without its attribute index (shadow rays).
VwHit rt_shadow(RtDag g, vec3 o, vec3 dir) { return vw_trace(g.header, g.words, g.levels, g.flags, o, dir, 0.0, 0.0, false); }

// vpl::surface: linear albedo and unit normal of attribute `index`.
void rt_surface(RtDag g, uint64_t index, out vec3 albedo, out vec3 n) {
    albedo = vw_unpack_color(vw_attr_get(g.color, index));
    n = vw_unpack_normal(vw_attr_get(g.normal, index));
}

// Twin of paraboloid::direction_to_pixel: hemisphere·R² + j·R + i, front = +x.
uint rt_dp_pixel(vec3 d, uint res) {
    float rcp = 1.0 / length(d);
    d = (vw_finite(rcp) && rcp > 0.0) ? d * rcp : vec3(1.0, 0.0, 0.0);
    uint h = d.x >= 0.0 ? 0u : 1u;
    float s = d.x >= 0.0 ? 1.0 + d.x : 1.0 - d.x;
    float fr = float(res);
    uint qy = min(uint(max(floor((d.y / s + 1.0) * 0.5 * fr), 0.0)), res - 1u);
    uint qz = min(uint(max(floor((d.z / s + 1.0) * 0.5 * fr), 0.0)), res - 1u);
    return h * res * res + qz * res + qy;
}

// Twin of gather::culled.
bool rt_culled(RtBounds b, vec3 x, vec3 n, float cutoff) {
    vec3 vs = x - b.center;
    float len = length(vs);
    if (dot(n, b.center - x) + b.radius <= 0.0) return true;
    if (len - b.radius > cutoff) return true;
    if (b.psi < RT_PI && len > 0.0) {
        float alpha = acos(clamp(dot(b.axis, vs / len), -1.0, 1.0));
        if (alpha > b.psi && sin(alpha - b.psi) * len > b.radius + 1e-4 * max(len, 1.0)) return true;
        if (b.hemi != 0u && dot(b.axis, x) - b.plane + b.spread * (len + b.radius) + 1e-4 * max(len, 1.0) <= 0.0)
            return true;
    }
    return false;
}

// Twin of gather::visible: the receiver voxel center q seen from view k at p. `pab` is
// paraboloid::pixel_angle_bound(res), computed on the host.
bool rt_visible(uint64_t maps, uint k, uint res, vec3 p, vec3 q, float cos_x, float depth_bias, float slope_bias,
                float pab) {
    vec3 w = q - p;
    float dq = length(w);
    uint pixel = rt_dp_pixel(w, res);
    uint64_t at = uint64_t(k) * uint64_t(2u * res * res) + uint64_t(pixel);
    float depth = RtFloat(maps + 4ul * at).f;
    float tan_x = sqrt(max(1.0 - cos_x * cos_x, 0.0)) / max(cos_x, 1e-4);
    return dq <= depth + depth_bias + slope_bias * dq * pab * min(tan_x, 4.0);
}

// Camera::ray_dir_at(i + 0.5, j + 0.5) (DESIGN §2).
vec3 rt_camera_dir(uvec2 px, uint width, uint height, float tan_half, float aspect, vec3 f, vec3 r, vec3 u) {
    float sx = (2.0 * (float(px.x) + 0.5) / float(width) - 1.0) * tan_half * aspect;
    float sy = (1.0 - 2.0 * (float(px.y) + 0.5) / float(height)) * tan_half;
    return normalize(f + sx * r + sy * u);
}

#endif

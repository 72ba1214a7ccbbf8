// Canonical-angle city views (seed §4.3): frame parameters, per-building data, the shear
// of §4.3.1 and the footprint depth of §4.3.2. CPU twins: src/passes/city/shear.rs and
// src/passes/city/footprint_depth.rs — keep the arithmetic in the same order.
#include "portable.glsl"


const uint CITY_CONTEXT = 0xFFFFFFFEu; // building id of context geometry (terrain, roads)
const uint CITY_NONE = 0xFFFFFFFFu;    // cleared id: nothing drawn

struct CityFrame {
    mat4 view_proj;
    vec4 eye;     // xyz camera position, w = canonical angle θc
    vec4 right;   // xyz R, w = tan(fovy/2)·aspect
    vec4 up;      // xyz U, w = tan(fovy/2)
    vec4 forward; // xyz F, w = 1 / footprint depth range
    vec4 light;   // xyz unit direction towards the light, w = ambient
    uvec4 flags;  // x: shear on, y: mask test on, z: width, w: height
};

struct CityBuilding {
    vec4 bmin;    // xyz box min
    vec4 bmax;    // xyz box max
    uvec4 edges;  // x: first footprint edge, y: edge count
};

layout(std430, set = 0, binding = 0) readonly buffer FrameBuf { CityFrame frame; };
layout(std430, set = 0, binding = 1) readonly buffer BuildingBuf { CityBuilding buildings[]; };
layout(std430, set = 0, binding = 2) readonly buffer EdgeBuf { vec4 edges[]; }; // (ax, az, bx, bz)

const float CITY_MIN_HORIZONTAL = 1e-4;

// (base y, s·d.x, s·d.z, applies) for building b: see shear.rs.
vec4 city_shear(uint b) {
    if (frame.flags.x == 0u || b >= uint(buildings.length())) return vec4(0.0);
    vec3 bmin = buildings[b].bmin.xyz, bmax = buildings[b].bmax.xyz;
    vec3 c = vec3(0.5 * (bmin.x + bmax.x), bmax.y, 0.5 * (bmin.z + bmax.z));
    vec3 v = frame.eye.xyz - c;
    float vh = length(v.xz);
    if (!(vh > CITY_MIN_HORIZONTAL * length(v))) return vec4(0.0);
    float theta = atan(v.y, vh);
    float delta = theta - frame.eye.w;
    if (!(delta > 0.0)) return vec4(0.0);
    float s = (1.0 - cos(delta)) * (vh / v.y) - sin(delta);
    vec2 d = v.xz / vh;
    return vec4(bmin.y, d * s, 1.0);
}

float city_cross(vec2 a, vec2 b) { return a.x * b.y - a.y * b.x; }

// Distance from the eye along the ground projection of the ray `dir` to the nearest point
// of building b's footprint (0 when the eye is above it). A projected ray that misses the
// footprint (possible only at the sides of strongly sheared buildings) falls back to the
// distance to the nearest footprint point.
float city_footprint_distance(uint b, vec3 dir) {
    vec2 o = frame.eye.xz;
    uint first = buildings[b].edges.x, count = buildings[b].edges.y;
    float len = length(dir.xz);
    bool has_dir = len > 1e-6;
    vec2 u = has_dir ? dir.xz / len : vec2(0.0);
    // One pass over the edges: the even–odd inside test and the nearest crossing.
    bool inside = false;
    float best = 1.0 / 0.0;
    for (uint k = 0u; k < count; ++k) {
        vec4 e = edges[first + k];
        if ((e.y > o.y) != (e.w > o.y)) {
            float x = e.x + (o.y - e.y) / (e.w - e.y) * (e.z - e.x);
            if (o.x < x) inside = !inside;
        }
        vec2 a = e.xy, ab = e.zw - e.xy;
        float denom = city_cross(u, ab);
        if (has_dir && abs(denom) >= 1e-12) {
            vec2 ao = a - o;
            float t = city_cross(ao, ab) / denom;
            float w = city_cross(ao, u) / denom;
            if (t >= 0.0 && w >= 0.0 && w <= 1.0) best = min(best, t);
        }
    }
    if (inside) return 0.0;
    if (!vw_finite(best)) {
        for (uint k = 0u; k < count; ++k) {
            vec4 e = edges[first + k];
            vec2 ab = e.zw - e.xy;
            float l2 = dot(ab, ab);
            float w = l2 > 0.0 ? clamp(dot(o - e.xy, ab) / l2, 0.0, 1.0) : 0.0;
            best = min(best, length(e.xy + w * ab - o));
        }
    }
    return best;
}

// The view ray through the pixel at gl_FragCoord-style coordinates (DESIGN.md §2).
vec3 city_pixel_ray(vec2 frag) {
    // Same operation order as Camera::ray_dir_at.
    float aspect = float(frame.flags.z) / float(frame.flags.w);
    float sx = (2.0 * frag.x / float(frame.flags.z) - 1.0) * frame.up.w * aspect;
    float sy = (1.0 - 2.0 * frag.y / float(frame.flags.w)) * frame.up.w;
    return normalize(frame.forward.xyz + sx * frame.right.xyz + sy * frame.up.xyz);
}

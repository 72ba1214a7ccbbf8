#version 460
// The G-buffer of a camera (twin of gather::gbuffer_cpu): primary ray to the leaves, the hit
// voxel's attributes, the point 1e-3 before the hit and a shadow ray towards the light
// (for a spot, only hits nearer than the light occlude).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "loop_guard.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    RtDag dag;
    uint64_t out_addr;     // RtPixel[width · height]
    vec4 eye;
    vec4 forward;
    vec4 right;
    vec4 up;
    vec4 light;            // xyz unit direction to the light (a spot: −axis), w = 1 for a spot
    vec4 spot;             // xyz spot position, w cos(half angle)
    uint width;
    uint height;
    float tan_half;
    float aspect;
    uint64_t guard_addr;   // the loop guard's flag (loop_guard.glsl)
} P;

layout(push_constant) uniform Push { uvec4 pc; };

void shade_pixel() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= P.width || px.y >= P.height) return;
    uint pixel = px.y * P.width + px.x;
    vec3 dir = rt_camera_dir(px, P.width, P.height, P.tan_half, P.aspect, P.forward.xyz, P.right.xyz, P.up.xyz);
    VwHit h = rt_trace(P.dag, P.eye.xyz, dir);
    RtPixel o;
    o.pos = vec3(0.0);
    o.t = -1.0;
    o.normal = vec3(0.0);
    o.direct = 0.0;
    o.albedo = vec3(0.0);
    o.hit = 0u;
    o.voxel = uvec3(0u);
    o.pad = 0u;
    if (h.found) {
        vec3 albedo, n;
        rt_surface(P.dag, h.index, albedo, n);
        vec3 x = P.eye.xyz + dir * (h.t - 1e-3);
        // Light::towards: a sun, or a spot with a hard-edged cone and 1 / max(d², 1).
        vec3 l = P.light.xyz;
        float dist = uintBitsToFloat(0x7f800000u), scale = 1.0;
        if (P.light.w != 0.0) {
            vec3 to = P.spot.xyz - x;
            float d2 = dot(to, to);
            dist = sqrt(d2);
            if (dist > 0.0) l = to / dist;
            scale = dot(l, P.light.xyz) >= P.spot.w ? 1.0 / max(d2, 1.0) : 0.0;
        }
        float direct = max(dot(n, l), 0.0) * scale;
        if (direct > 0.0) {
            VwHit s = rt_shadow(P.dag, x, l);
            if (s.found && s.t < dist) direct = 0.0;
        }
        o.pos = x;
        o.t = h.t;
        o.normal = n;
        o.direct = direct;
        o.albedo = albedo;
        o.hit = 1u;
        o.voxel = h.coords;
    }
    RtPixels(P.out_addr).p[pixel] = o;
}

void main() {
    shade_pixel();
    vw_loop_guard(P.guard_addr);
}

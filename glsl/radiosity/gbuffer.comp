#version 460
// The G-buffer of a camera (twin of gather::gbuffer_cpu): primary ray to the leaves, the hit
// voxel's attributes, the point 1e-3 before the hit and a shadow ray towards the light.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    RtDag dag;
    uint64_t out_addr;     // RtPixel[width · height]
    vec4 eye;
    vec4 forward;
    vec4 right;
    vec4 up;
    vec4 light;            // xyz unit direction to the light
    uint width;
    uint height;
    float tan_half;
    float aspect;
} P;

layout(push_constant) uniform Push { uvec4 pc; };

void main() {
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
        float direct = max(dot(n, P.light.xyz), 0.0);
        if (direct > 0.0 && rt_trace(P.dag, x, P.light.xyz).found) direct = 0.0;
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

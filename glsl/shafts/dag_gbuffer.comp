#version 460
// The light-shaft G-buffer of a voxel DAG from the radiosity G-buffer of the same camera
// (glsl/radiosity/gbuffer.comp; twin of shafts::dag_source::dag_gbuffer_cpu): the hit's view
// depth d = t (dir · F) as the z/w a perspective raster would store, z = far (d − near) /
// (d (far − near)) (shaft_ray_length inverts it), 1 on a miss; albedo and normal with w = 1
// on a hit, 0 on a miss.
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
// RtPixel (src/passes/radiosity/gather.rs GPixel): [pos, t], [normal, direct], [albedo, hit], [voxel, pad].
layout(std430, binding = 1) readonly buffer Pixels { vec4 px[]; };
layout(std430, binding = 2) writeonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 3) writeonly buffer AlbedoBuf { vec4 albedo[]; };
layout(std430, binding = 4) writeonly buffer NormalBuf { vec4 normal[]; };

void main() {
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= frame.size.x || id.y >= frame.size.y) return;
    uint p = id.y * frame.size.x + id.x;
    vec4 a = px[4u * p];
    vec4 n = px[4u * p + 1u];
    vec4 c = px[4u * p + 2u];
    if (floatBitsToUint(c.w) == 0u) {
        depth[p] = 1.0;
        albedo[p] = vec4(0.0);
        normal[p] = vec4(0.0);
        return;
    }
    vec3 dir = shaft_ray_dir(frame, id.x, id.y);
    float near = frame.up.w, far = frame.forward.w;
    float d = max(a.w * dot(dir, frame.forward.xyz), near);
    depth[p] = clamp(far * (d - near) / (d * (far - near)), 0.0, 1.0);
    albedo[p] = vec4(c.xyz, 1.0);
    normal[p] = vec4(n.xyz, 1.0);
}

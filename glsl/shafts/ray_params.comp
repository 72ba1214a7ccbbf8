#version 460
// Per-pixel view-ray parameters from the G-buffer depth: ray length s and linearized
// depth (for the TF lookup and the depth-aware upsampling), at full resolution or at
// 1/factor per axis (the low-res pixel reads the full-res depth texel containing its
// center, as upsample::depth_at_low_res). CPU twins: ShaftFrame::ray_length,
// tf::linearize_depth.
#extension GL_GOOGLE_include_directive : require
#include "shafts_frame.glsl"
layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, binding = 0) readonly buffer FrameBuf { ShaftFrame frame; };
layout(std430, binding = 1) readonly buffer DepthBuf { float depth[]; };
layout(std430, binding = 2) writeonly buffer LenBuf { float ray_len[]; };
layout(std430, binding = 3) writeonly buffer LinBuf { float lin_depth[]; };
layout(push_constant) uniform Push { uint width, height; } pc;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) return;
    uint fw = frame.size.x, fh = frame.size.y;
    uint x = min(uint((float(p.x) + 0.5) * float(fw) / float(pc.width)), fw - 1u);
    uint y = min(uint((float(p.y) + 0.5) * float(fh) / float(pc.height)), fh - 1u);
    float z = depth[y * fw + x];
    // The ray through this pixel of a pc.width × pc.height image of the same camera.
    float sx = (2.0 * (float(p.x) + 0.5) / float(pc.width) - 1.0) * frame.eye.w * (float(pc.width) / float(pc.height));
    float sy = (1.0 - 2.0 * (float(p.y) + 0.5) / float(pc.height)) * frame.eye.w;
    vec3 dir = normalize(frame.forward.xyz + sx * frame.right.xyz + sy * frame.up.xyz);
    float n = frame.up.w, f = frame.forward.w;
    float d = n * f / (f - clamp(z, 0.0, 1.0) * (f - n));
    uint o = p.y * pc.width + p.x;
    ray_len[o] = d / dot(dir, frame.forward.xyz);
    lin_depth[o] = (d - n) / (f - n);
}

#version 460
// The ray caster's output (8 words per pixel: packed sRGB8 color, voxel, level, index,
// grid-space distance t) resolved into a host's image formats: tightly packed color (RGBA
// or BGRA byte order) and a depth value in the host's convention, depth = p32 / d − p22 for
// the view-space distance d (world units) of the hit, clamped to [0, 1]; misses get the
// far plane's value. As dag_raycast/resolve.rs computes it, operation for operation.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint bgra;
    float far_value;
    float sx_scale;   // tan(fovy / 2) · aspect
    float sy_scale;   // tan(fovy / 2)
    float grid_scale; // grid units per world unit
    float p22;
    float p32;
    uint pad0;
    uint pad1;
    uint pad2;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Raycast { uint words[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Color { uint color[]; };
layout(std430, set = 0, binding = 2) writeonly buffer Depth { float depth[]; };

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) return;
    uint i = p.y * pc.width + p.x;
    uint c = words[8u * i];
    if (pc.bgra != 0u) {
        c = (c & 0xFF00FF00u) | ((c & 0xFFu) << 16) | ((c >> 16) & 0xFFu);
    }
    color[i] = c;
    if (words[8u * i + 4u] == 0xFFFFFFFFu) {
        depth[i] = pc.far_value;
        return;
    }
    precise float t = uintBitsToFloat(words[8u * i + 7u]);
    // The unit ray through the pixel center (camera.rs ray_dir_at) has forward component
    // 1 / |(1, sx, sy)|; the hit's view depth is t times that.
    precise float sx = (2.0 * (float(p.x) + 0.5) / float(pc.width) - 1.0) * pc.sx_scale;
    precise float sy = (1.0 - 2.0 * (float(p.y) + 0.5) / float(pc.height)) * pc.sy_scale;
    precise float len = sqrt(1.0 + sx * sx + sy * sy);
    precise float d = t / len / pc.grid_scale;
    precise float z = pc.p32 / d - pc.p22;
    depth[i] = clamp(z, 0.0, 1.0);
}

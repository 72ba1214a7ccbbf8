#version 460
// Transfer-function lookup (seed §5.4.2): per pixel, the baked TF (RGBA, row-major,
// row 0 = depth 0) sampled bilinearly at (average visibility, linear depth), clamped to
// the texel centers. Same arithmetic and order as TfTexture::lookup.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint tf_w;
    uint tf_h;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Vis { float vis[]; };
layout(std430, set = 0, binding = 1) readonly buffer Depth { float depth[]; };
layout(std430, set = 0, binding = 2) readonly buffer Tf { vec4 tf[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Out { vec4 color[]; };

vec4 t(uint i, uint j) { return tf[j * pc.tf_w + i]; }

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= pc.width || px.y >= pc.height) return;
    uint o = px.y * pc.width + px.x;
    float w = float(pc.tf_w), h = float(pc.tf_h);
    float x = clamp(clamp(vis[o], 0.0, 1.0) * w - 0.5, 0.0, w - 1.0);
    float y = clamp(clamp(depth[o], 0.0, 1.0) * h - 0.5, 0.0, h - 1.0);
    uint x0 = uint(floor(x)), y0 = uint(floor(y));
    uint x1 = min(x0 + 1u, pc.tf_w - 1u), y1 = min(y0 + 1u, pc.tf_h - 1u);
    float fx = x - float(x0), fy = y - float(y0);
    vec4 top = t(x0, y0) + (t(x1, y0) - t(x0, y0)) * fx;
    vec4 bot = t(x0, y1) + (t(x1, y1) - t(x0, y1)) * fx;
    color[o] = top + (bot - top) * fy;
}

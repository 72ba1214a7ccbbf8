#version 460
// Depth-aware (joint bilateral) upsampling, as upsample::upsample: four bilinear taps of
// the low-res term, each weighted by exp(−|z − z_k| / σ); bilinear where the total
// weight is below min_weight.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint low_w;
    uint low_h;
    float sigma;
    float min_weight;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Low { float low[]; };
layout(std430, set = 0, binding = 1) readonly buffer LowDepth { float low_depth[]; };
layout(std430, set = 0, binding = 2) readonly buffer Depth { float depth[]; };
layout(std430, set = 0, binding = 3) writeonly buffer Out { float up[]; };

void main() {
    uvec2 px = gl_GlobalInvocationID.xy;
    if (px.x >= pc.width || px.y >= pc.height) return;
    float lw = float(pc.low_w), lh = float(pc.low_h);
    float x = clamp((float(px.x) + 0.5) * lw / float(pc.width) - 0.5, 0.0, lw - 1.0);
    float y = clamp((float(px.y) + 0.5) * lh / float(pc.height) - 0.5, 0.0, lh - 1.0);
    uint x0 = uint(floor(x)), y0 = uint(floor(y));
    uint x1 = min(x0 + 1u, pc.low_w - 1u), y1 = min(y0 + 1u, pc.low_h - 1u);
    float fx = x - float(x0), fy = y - float(y0);
    uvec2 t[4] = uvec2[4](uvec2(x0, y0), uvec2(x1, y0), uvec2(x0, y1), uvec2(x1, y1));
    float b[4] = float[4]((1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy);
    float z = depth[px.y * pc.width + px.x];
    float num = 0.0, den = 0.0, bil = 0.0;
    for (int k = 0; k < 4; ++k) {
        uint o = t[k].y * pc.low_w + t[k].x;
        float v = low[o];
        float w = b[k] * exp(-abs(z - low_depth[o]) / pc.sigma);
        num += w * v;
        den += w;
        bil += b[k] * v;
    }
    up[px.y * pc.width + px.x] = den < pc.min_weight ? bil : num / den;
}

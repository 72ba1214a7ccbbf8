#version 460
// 1D epipolar dilation (seed Eq. 5.3, sign = +1, minimum) and its adjoint erosion
// (sign = −1, maximum) of a shadow map: texel t walks kernel − 1 texels toward (away
// from) the epipole l with nearest-texel lookups, and each sample z_s is moved along its
// view ray to t's distance from l: d / (d − sign·k) · (z_s − z_l) + z_l.
// Every step repeats epipolar.rs operation by operation; `precise` forbids fused
// multiply-adds and reassociation so the f32 roundings (and so the sampled texels) match.
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    uint kernel;
    float sign;
    float lx;
    float ly;
    float lz;
    uint pad;
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Src { float src[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Dst { float dst[]; };

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x >= pc.width || t.y >= pc.height) return;
    float z = src[t.y * pc.width + t.x];
    precise float cx = float(t.x) + 0.5;
    precise float cy = float(t.y) + 0.5;
    precise float tx = pc.lx - cx;
    precise float ty = pc.ly - cy;
    precise float d = sqrt(tx * tx + ty * ty);
    if (!(d < 1e-6)) {
        precise float ux = tx / d * pc.sign;
        precise float uy = ty / d * pc.sign;
        for (uint k = 1u; k < pc.kernel; ++k) {
            precise float fk = float(k);
            precise float ds = d - pc.sign * fk;
            if (ds <= 1e-6) break;
            precise float px = cx + ux * fk;
            precise float py = cy + uy * fk;
            // Map::at_point: texel (i, j) covers [i, i+1)×[j, j+1); stop at the edge.
            if (!(px >= 0.0 && py >= 0.0) || px >= float(pc.width) || py >= float(pc.height)) break;
            float zs = src[uint(py) * pc.width + uint(px)];
            precise float m = d / ds * (zs - pc.lz) + pc.lz;
            z = pc.sign > 0.0 ? min(z, m) : max(z, m);
        }
    }
    dst[t.y * pc.width + t.x] = z;
}

#version 460
// 2D grayscale morphology of a shadow map over the disc dx² + dy² ≤ r² (seed §5.4.1):
// dilation = minimum depth (occluders grow), erosion = maximum. Texels outside the map
// are skipped, as in the CPU reference (morph.rs); min/max of the same values in any
// order give bit-identical results. Each row's half width is found in the shader with the
// CPU's exact test float(dx² + dy²) ≤ r² (int→float and r² are correctly rounded).
layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push {
    uint width;
    uint height;
    int n;         // floor(r): the disc's half extent
    float r2;      // r·r as the CPU computes it
    uint take_max; // 0: dilation (min), 1: erosion (max)
} pc;

layout(std430, set = 0, binding = 0) readonly buffer Src { float src[]; };
layout(std430, set = 0, binding = 1) writeonly buffer Dst { float dst[]; };

bool inside(int dx, int dy) { return float(dx * dx + dy * dy) <= pc.r2; }

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x >= pc.width || t.y >= pc.height) return;
    int i = int(t.x), j = int(t.y);
    float v = src[t.y * pc.width + t.x];
    int y0 = max(j - pc.n, 0), y1 = min(j + pc.n, int(pc.height) - 1);
    for (int y = y0; y <= y1; ++y) {
        int dy = y - j;
        // dx = 0 is always inside (dy² ≤ n² ≤ r²); widen/narrow a sqrt guess to the exact edge.
        int w = min(int(sqrt(max(pc.r2 - float(dy * dy), 0.0))), pc.n);
        while (w < pc.n && inside(w + 1, dy)) ++w;
        while (w > 0 && !inside(w, dy)) --w;
        int x0 = max(i - w, 0), x1 = min(i + w, int(pc.width) - 1);
        uint row = uint(y) * pc.width;
        if (pc.take_max != 0u) {
            for (int x = x0; x <= x1; ++x) v = max(v, src[row + uint(x)]);
        } else {
            for (int x = x0; x <= x1; ++x) v = min(v, src[row + uint(x)]);
        }
    }
    dst[t.y * pc.width + t.x] = v;
}

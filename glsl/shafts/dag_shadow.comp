#version 460
// The scattering (and surface) shadow map of a voxel DAG: one orthographic ray per texel from
// the light box's near face along F (twin of shafts::dag_source::dag_shadow_cpu), the light
// depth z = t / e_z of the nearest hit, 1 where the ray leaves the grid. The same texel
// layout as the raster shadow map (gpu_raster.rs): column 0 at x_min, row 0 at y_max.
#extension GL_GOOGLE_include_directive : require
#include "dag_trace.glsl"
#include "loop_guard.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(std430, set = 0, binding = 0) readonly buffer Params {
    uint64_t header_addr;
    uint64_t words_addr;
    uint levels;
    uint flags;
    uint size;
    uint pad;
    vec4 right;    // xyz the light box's R axis, w x_min
    vec4 up;       // xyz U, w y_min
    vec4 forward;  // xyz F (away from the light), w z_min
    vec4 extent;   // the box's extents along R, U, F
    uint64_t guard_addr;
} P;

layout(std430, set = 0, binding = 1) writeonly buffer Depth { float depth[]; };

void main() {
    uvec2 t = gl_GlobalInvocationID.xy;
    if (t.x < P.size && t.y < P.size) {
        float u = (float(t.x) + 0.5) / float(P.size);
        float v = (float(t.y) + 0.5) / float(P.size);
        float rx = P.right.w + u * P.extent.x;
        float uy = P.up.w + (1.0 - v) * P.extent.y;
        vec3 o = P.right.xyz * rx + P.up.xyz * uy + P.forward.xyz * P.forward.w;
        VwHit h = vw_trace(P.header_addr, P.words_addr, P.levels, P.flags, o, P.forward.xyz, 0.0, 0.0, false);
        depth[t.y * P.size + t.x] = h.found ? min(h.t / P.extent.z, 1.0) : 1.0;
    }
    vw_loop_guard(P.guard_addr);
}

#version 460
// Writes shaded color (sRGB target: the hardware encodes) and the triangle id for the
// coverage comparison with the CPU rasterizer.
layout(push_constant) uniform Push {
    mat4 view_proj;
    vec4 light_dir;
} pc;

layout(location = 0) in vec3 v_normal;
layout(location = 1) in vec3 v_color;

layout(location = 0) out vec4 out_color;
layout(location = 1) out uint out_id;

void main() {
    vec3 n = normalize(v_normal);
    // Two-sided: the mesh is rendered without culling.
    float ndl = abs(dot(n, pc.light_dir.xyz));
    out_color = vec4(v_color * (0.2 + 0.8 * ndl), 1.0);
    out_id = uint(gl_PrimitiveID);
}

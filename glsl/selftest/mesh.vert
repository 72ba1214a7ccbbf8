#version 460
// Reference raster pipeline: world-space vertices through the DESIGN.md §2 camera.
layout(push_constant) uniform Push {
    mat4 view_proj;
    vec4 light_dir; // xyz: unit direction towards the light
} pc;

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec3 in_color;

layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec3 v_color;

void main() {
    gl_Position = pc.view_proj * vec4(in_position, 1.0);
    v_normal = in_normal;
    v_color = in_color;
}

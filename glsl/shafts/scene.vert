#version 460
// Scene vertices through a view-projection (the light's orthographic one for the shadow
// map, the camera's for the G-buffer).
layout(push_constant) uniform Push { mat4 view_proj; } pc;

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec2 in_uv;
layout(location = 3) in vec3 in_color;
layout(location = 4) in uint in_material;

layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec2 v_uv;
layout(location = 2) out vec3 v_color;
layout(location = 3) flat out uint v_material;

void main() {
    gl_Position = pc.view_proj * vec4(in_position, 1.0);
    v_normal = in_normal;
    v_uv = in_uv;
    v_color = in_color;
    v_material = in_material;
}

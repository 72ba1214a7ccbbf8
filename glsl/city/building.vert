#version 460
// Every city vertex: buildings get their canonical-angle shear (seed §4.3.1), context
// geometry (id CITY_CONTEXT) is drawn as it is.
#extension GL_GOOGLE_include_directive : require
#include "city.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) in vec3 in_color;
layout(location = 3) in uint in_building;

layout(location = 0) out vec3 v_normal;
layout(location = 1) out vec3 v_color;
layout(location = 2) flat out uint v_building;

void main() {
    vec3 p = in_position;
    vec3 n = in_normal;
    if (in_building != CITY_CONTEXT) {
        vec4 sh = city_shear(in_building);
        if (sh.w != 0.0) {
            float h = p.y - sh.x;
            p = vec3(p.x + sh.y * h, p.y, p.z + sh.z * h);
            n = vec3(n.x, n.y - (sh.y * n.x + sh.z * n.z), n.z);
        }
    }
    gl_Position = frame.view_proj * vec4(p, 1.0);
    v_normal = n;
    v_color = in_color;
    v_building = in_building;
}

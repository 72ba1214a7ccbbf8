#version 460
// Pass 1 of the occlusion test (seed §4.3.2): depth = distance to the nearest
// intersection of the ground-projected pixel ray with this building's footprint, so the
// depth test keeps, per pixel, the building whose footprint comes first; writes its id.
#extension GL_GOOGLE_include_directive : require
#include "city.glsl"

layout(location = 2) flat in uint v_building;
layout(location = 0) out uint out_id;

void main() {
    float dist = city_footprint_distance(v_building, city_pixel_ray(gl_FragCoord.xy));
    gl_FragDepth = clamp(dist * frame.forward.w, 0.0, 1.0);
    out_id = v_building;
}

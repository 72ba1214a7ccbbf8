// Per-frame parameters of the light-shaft compute passes (src/passes/shafts/frame.rs).
struct ShaftFrame {
    mat4 light_vp;
    vec4 eye;       // xyz, w = tan(fovy/2)
    vec4 right;     // xyz, w = aspect
    vec4 up;        // xyz, w = near
    vec4 forward;   // xyz, w = far
    vec4 light_dir; // xyz toward the light, w = shadow bias
    uvec4 size;     // width, height, shadow-map size, naive steps
    vec4 medium;    // sigma_t, albedo, g, light radiance
    vec4 shading;   // sun, ambient
    vec4 sky;
};

// Camera::ray_dir_at, same operation order.
vec3 shaft_ray_dir(ShaftFrame f, uint i, uint j) {
    float x = float(i) + 0.5, y = float(j) + 0.5;
    float sx = (2.0 * x / float(f.size.x) - 1.0) * f.eye.w * f.right.w;
    float sy = (1.0 - 2.0 * y / float(f.size.y)) * f.eye.w;
    return normalize(f.forward.xyz + sx * f.right.xyz + sy * f.up.xyz);
}

// ShaftFrame::ray_length.
float shaft_ray_length(ShaftFrame f, vec3 dir, float z) {
    float n = f.up.w, fa = f.forward.w;
    float d = n * fa / (fa - clamp(z, 0.0, 1.0) * (fa - n));
    return d / dot(dir, f.forward.xyz);
}

// LightView::to_texel: (u, v, light depth).
vec3 shaft_to_texel(ShaftFrame f, vec3 p) {
    vec3 n = (f.light_vp * vec4(p, 1.0)).xyz;
    float s = float(f.size.z);
    return vec3((n.x + 1.0) * 0.5 * s, (n.y + 1.0) * 0.5 * s, n.z);
}

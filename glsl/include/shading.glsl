// Twins of src/dag/attr.rs and src/image_io.rs: packed sRGB8 colors, octahedral normals.
#ifndef VW_SHADING_GLSL
#define VW_SHADING_GLSL

float vw_srgb_to_linear(float c) {
    return c <= 0.04045 ? c / 12.92 : pow((c + 0.055) / 1.055, 2.4);
}

float vw_linear_to_srgb(float c) {
    c = clamp(c, 0.0, 1.0);
    return c <= 0.0031308 ? c * 12.92 : 1.055 * pow(c, 1.0 / 2.4) - 0.055;
}

vec3 vw_unpack_color(uint v) {
    return vec3(vw_srgb_to_linear(float(v & 0xffu) / 255.0), vw_srgb_to_linear(float((v >> 8u) & 0xffu) / 255.0),
                vw_srgb_to_linear(float((v >> 16u) & 0xffu) / 255.0));
}

uint vw_pack_srgb8(vec3 c) {
    uvec3 b = uvec3(vec3(vw_linear_to_srgb(c.x), vw_linear_to_srgb(c.y), vw_linear_to_srgb(c.z)) * 255.0 + 0.5);
    return b.x | (b.y << 8u) | (b.z << 16u) | (0xffu << 24u);
}

vec3 vw_unpack_normal(uint v) {
    // 16-bit snorm octahedral coordinates, x low, y high.
    float ex = max(float(int(v << 16u) >> 16) / 32767.0, -1.0);
    float ey = max(float(int(v) >> 16) / 32767.0, -1.0);
    vec3 n = vec3(ex, ey, 1.0 - abs(ex) - abs(ey));
    if (n.z < 0.0) {
        n.x = (1.0 - abs(ey)) * (ex >= 0.0 ? 1.0 : -1.0);
        n.y = (1.0 - abs(ex)) * (ey >= 0.0 ? 1.0 : -1.0);
    }
    float len = length(n);
    return len > 0.0 ? n / len : vec3(0.0, 1.0, 0.0);
}

#endif

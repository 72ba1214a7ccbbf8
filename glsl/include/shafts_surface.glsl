// Materials of the light-shaft scenes: nearest-texel texture lookups and the alpha
// cutout. CPU twin: ShaftScene::texel / ShaftScene::surface (src/passes/shafts/scene.rs).
#include "portable.glsl"

struct ShaftMaterial {
    float cutoff; // < 0: opaque
    float alpha;
    int texture;  // −1: none
    uint pad;
};
struct ShaftTexture {
    uint offset, width, height, wrap;
};

layout(std430, set = 0, binding = 0) readonly buffer MaterialBuf { ShaftMaterial materials[]; };
layout(std430, set = 0, binding = 1) readonly buffer TextureBuf { ShaftTexture textures[]; };
layout(std430, set = 0, binding = 2) readonly buffer TexelBuf { uint texels[]; };

int shaft_wrap(int i, int n, uint code) {
    if (code == 0u) return vw_floor_mod(i, n);
    if (code == 1u) return clamp(i, 0, n - 1);
    int p = vw_floor_mod(i, 2 * n);
    return p < n ? p : 2 * n - 1 - p;
}

vec4 shaft_texel(uint t, vec2 uv) {
    ShaftTexture tex = textures[t];
    float fx = floor(uv.x * float(tex.width));
    float fy = floor(uv.y * float(tex.height));
    int x = vw_finite(fx) ? int(clamp(fx, -1e9, 1e9)) : 0;
    int y = vw_finite(fy) ? int(clamp(fy, -1e9, 1e9)) : 0;
    x = shaft_wrap(x, int(tex.width), tex.wrap & 3u);
    y = shaft_wrap(y, int(tex.height), (tex.wrap >> 2) & 3u);
    uint p = texels[tex.offset + uint(y) * tex.width + uint(x)];
    return vec4(float(p & 255u), float((p >> 8) & 255u), float((p >> 16) & 255u), float(p >> 24)) / 255.0;
}

// Albedo in rgb; a = 0 when the alpha cutout discards the fragment.
vec4 shaft_surface(uint material, vec2 uv, vec3 color) {
    ShaftMaterial m = materials[material];
    vec4 t = m.texture >= 0 ? shaft_texel(uint(m.texture), uv) : vec4(1.0);
    if (m.cutoff >= 0.0 && t.w * m.alpha < m.cutoff) return vec4(0.0);
    return vec4(color * t.rgb, 1.0);
}

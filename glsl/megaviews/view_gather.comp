#version 460
// View tree build: the caller index of every sorted view (`order`) and the views in sorted
// order.
#extension GL_GOOGLE_include_directive : require
#define VW_VIEW_BUILD
#include "megaviews_views.glsl"

layout(local_size_x = 256) in;

void main() {
    uint i = vw_group() * 256u + gl_LocalInvocationID.x;
    if (i >= vw_n()) {
        return;
    }
    uint caller = uint(VwU64(pc.keys).v[i] & 0x7ffffffful);
    VwU32(pc.order).v[i] = caller;
    VwViews(pc.sorted).v[i] = VwViews(pc.views).v[caller];
}

#version 450
// One level of the depth pyramid for occlusion culling: each texel is the farthest depth
// (reversed-Z: the smallest value) of the up to 2×2 texels below it. Level k texel (x, y) so
// covers exactly the pixels [x·2^k, (x+1)·2^k) × [y·2^k, (y+1)·2^k) of the frame (clipped to
// it), and a glyph whose nearest depth is below all of those texels is hidden there.
#include "common/cull.glsl"

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    Floats src;
    Floats dst;
    uvec2 src_size;
    uvec2 dst_size;
} push;

void main() {
    uvec2 src_size = push.src_size, dst_size = push.dst_size;
    uint texels = dst_size.x * dst_size.y;
    // A grid-stride loop: the dispatch is capped at the guaranteed 65535 groups.
    uint stride = gl_NumWorkGroups.x * gl_WorkGroupSize.x;
    for (uint i = gl_GlobalInvocationID.x; i < texels; i += stride) {
        uvec2 t = uvec2(i % dst_size.x, i / dst_size.x);
        uvec2 a = t * 2u;
        uvec2 b = min(a + 1u, src_size - 1u);  // the odd edge: its last texel twice
        float d = min(min(push.src.v[a.y * src_size.x + a.x], push.src.v[a.y * src_size.x + b.x]),
                      min(push.src.v[b.y * src_size.x + a.x], push.src.v[b.y * src_size.x + b.x]));
        push.dst.v[i] = d;
    }
}

#version 450
// Antialiasing, first compute pass (README, "Antialiasing"; engine: render::antialias): lists
// the silhouette pixels. A pixel whose 3×3 neighbourhood of centres sees one glyph, or none,
// everywhere is left as the glyph pass drew it: silhouettes are convex, so the glyph covering
// the nine centres covers the whole pixel. Every other pixel is appended to the list that
// antialias_shade.comp then works through, 64 to a group, so the costly exact recasting runs
// on full SIMD lanes of silhouette pixels only (a full-screen fragment pass ran it for the
// busiest lane of each stamp, and paid the neighbourhood loop on every pixel).
//
// Each invocation takes a run of AA_RUN pixels of one row: it reads the 3 × (AA_RUN + 2) ids
// around the run once (3.75 reads per pixel rather than 9), tests its pixels from columns that
// agree top to bottom, and appends them with one atomic (rather than one per pixel).
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_control_flow_attributes : require
#include "common/config.glsl"
#include "common/antialias.glsl"

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    AaIds ids;
    AaSilhouettes list;
    uvec2 size;
    uint max_groups;  // engine: render::antialias::shading_groups_cap
} push;

uint id_at(ivec2 q, uvec2 size) {
    q = clamp(q, ivec2(0), ivec2(size) - 1);
    return push.ids.w[2u * (uint(q.y) * size.x + uint(q.x))];
}

void main() {
    uvec2 size = push.size;
    uint runs_per_row = (size.x + AA_RUN - 1u) / AA_RUN;
    uint run = LINEAR_GROUP * 64u + gl_LocalInvocationID.x;
    if (run >= runs_per_row * size.y) return;
    int y = int(run / runs_per_row);
    int x0 = int((run % runs_per_row) * AA_RUN);

    // Column c of the window (pixel x0 + c - 1): its middle id, and whether the rows above
    // and below hold the same.
    uint middle[AA_RUN + 2u];
    bool upright[AA_RUN + 2u];
    [[unroll]] for (uint c = 0u; c < AA_RUN + 2u; ++c) {
        ivec2 q = ivec2(x0 + int(c) - 1, y);
        middle[c] = id_at(q, size);
        upright[c] = id_at(q - ivec2(0, 1), size) == middle[c]
                  && id_at(q + ivec2(0, 1), size) == middle[c];
    }
    uint mixed = 0u;  // bit j: pixel x0 + j is a silhouette pixel
    [[unroll]] for (uint j = 0u; j < AA_RUN; ++j) {
        bool one = upright[j] && upright[j + 1u] && upright[j + 2u]
                && middle[j] == middle[j + 1u] && middle[j + 2u] == middle[j + 1u];
        if (!one && uint(x0) + j < size.x) mixed |= 1u << j;
    }
    uint n = bitCount(mixed);
    if (n == 0u) return;
    uint slot = atomicAdd(push.list.count, n);
    uint first = uint(y) * size.x + uint(x0);
    for (uint k = 0u; mixed != 0u; ++k) {
        int j = findLSB(mixed);
        mixed &= mixed - 1u;
        push.list.px[slot + k] = first + uint(j);
    }
    // The shading groups the slots just taken start (one per AA_GROUP, at most max_groups).
    uint started = min((slot + n + AA_GROUP - 1u) / AA_GROUP, push.max_groups)
                 - min((slot + AA_GROUP - 1u) / AA_GROUP, push.max_groups);
    if (started != 0u) atomicAdd(push.list.groups.x, started);
}

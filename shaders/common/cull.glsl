#ifndef COMMON_CULL_GLSL
#define COMMON_CULL_GLSL
// Two-phase occlusion culling (engine: render::occlusion): the per-frame parameters, reached
// through buffer device addresses, shared by the cull and depth-pyramid passes.
#extension GL_EXT_buffer_reference : require

// Instance records as 16-byte words (two per 32-byte record): copied whole into the list of
// glyphs to draw, and decoded for their bounds.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer Records {
    uvec4 w[];
};
layout(buffer_reference, std430, buffer_reference_align = 4) buffer Flags {
    uint f[];
};
layout(buffer_reference, std430, buffer_reference_align = 4) buffer Floats {
    float v[];
};
// Two VkDrawIndexedIndirectCommand: the early pass's (glyphs visible last frame, listed from
// the front of the draw list) and the late pass's (newly visible, listed from the back).
layout(buffer_reference, std430, buffer_reference_align = 4) buffer Draws {
    uint early_index_count;
    uint early_instance_count;
    uint early_first_index;
    int early_vertex_offset;
    uint early_first_instance;
    uint late_index_count;
    uint late_instance_count;
    uint late_first_index;
    int late_vertex_offset;
    uint late_first_instance;
};

const uint MAX_LEVELS = 16u;

layout(buffer_reference, std430, buffer_reference_align = 16) buffer CullParams {
    mat4 view_proj;
    vec4 eye_near;      // xyz eye (relative to the scene origin), w near plane
    vec4 forward;
    uvec4 size_count;   // width, height, glyph count, pyramid levels
    uvec4 level[MAX_LEVELS];  // per pyramid level: offset (floats), width, height
    Records src;        // all glyphs
    Records list;       // the glyphs to draw (count slots)
    Flags visible;      // 1 where the glyph was visible in the last frame's late test
    Draws draws;
    Floats pyramid;     // level 0 is the frame's depth, each next level the min of 2×2
    Flags origins;      // with effects: each listed slot's record index (push.keep_origins)
};
#endif  // COMMON_CULL_GLSL

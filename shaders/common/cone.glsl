#ifndef COMMON_CONE_GLSL
#define COMMON_CONE_GLSL
// The 32-byte cone record (engine: scene::cone::ConeInstance) as the compute passes read it
// (antialiasing's shading, the effect maps): the rotation words at byte 16.
#extension GL_EXT_buffer_reference : require
#include "common/glyph.glsl"

struct ConeRecord {
    vec3 center;
    float half_size;
    uint rot_lo;
    uint rot_hi;
    float half_angle;
    uint color;  // RGBA8 unorm
};
layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer ConeRecords {
    ConeRecord c[];
};

// The cone frame's rotation (local y: the axis).
mat3 cone_rotation(ConeRecord r) {
    return rotation_matrix(unpack_rotation(uvec2(r.rot_lo, r.rot_hi)));
}

// The cone's shape: its box's half size s, cos θ and sin θ.
vec3 cone_shape(ConeRecord r) {
    return vec3(r.half_size, cos(r.half_angle), sin(r.half_angle));
}
#endif  // COMMON_CONE_GLSL

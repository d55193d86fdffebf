#ifndef COMMON_CONE_GLSL
#define COMMON_CONE_GLSL
// The 32-byte cone record (engine: scene::cone::ConeInstance) as the compute passes read it
// (antialiasing's shading, the effect maps): the rotation words at byte 16.
#extension GL_EXT_buffer_reference : require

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
#endif  // COMMON_CONE_GLSL

#ifndef COMMON_GLYPH_GLSL
#define COMMON_GLYPH_GLSL
// Decoding of the 32-byte ellipsoid instance record (engine: scene::glyph::EllipsoidInstance).

// "Smallest three" quaternion in 64 bits (words: lo, hi): index << 62 | a << 40 | b << 20 | c,
// the dropped component is the largest and positive, a, b, c are 20-bit codes of
// [-1/sqrt2, 1/sqrt2] with 2^20 - 2 steps (so that 0 is exact).
vec4 unpack_rotation(uvec2 words) {
    uint lo = words.x, hi = words.y;
    uint largest = hi >> 30;
    uint a = (hi >> 8) & 0xFFFFFu;
    uint b = (lo >> 20) | ((hi & 0xFFu) << 12);
    uint c = lo & 0xFFFFFu;
    vec3 abc = vec3(a, b, c) / 1048574.0;
    abc = (abc * 2.0 - 1.0) * 0.70710678;
    float d = sqrt(max(0.0, 1.0 - dot(abc, abc)));
    vec4 q;
    if (largest == 0u) q = vec4(d, abc.x, abc.y, abc.z);
    else if (largest == 1u) q = vec4(abc.x, d, abc.y, abc.z);
    else if (largest == 2u) q = vec4(abc.x, abc.y, d, abc.z);
    else q = vec4(abc.x, abc.y, abc.z, d);
    return normalize(q);  // (x, y, z, w)
}

// Radii: the largest as a float, the other two as ratio codes of -log2(ratio) * 2048.
vec3 unpack_radii(float largest, uvec2 ratio_codes) {
    return largest * vec3(1.0, exp2(-vec2(ratio_codes) / 2048.0));
}

mat3 rotation_matrix(vec4 q) {
    float x = q.x, y = q.y, z = q.z, w = q.w;
    return mat3(
        1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y),
        2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x),
        2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y));
}
#endif  // COMMON_GLYPH_GLSL

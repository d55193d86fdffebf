#ifndef COMMON_ANTIALIAS_GLSL
#define COMMON_ANTIALIAS_GLSL
// Antialiasing (README, "Effects"; engine: render::antialias). The glyph pass records per pixel
// the nearest glyph at the pixel centre, as the splat path does: a 64-bit atomicMax of
// (reversed-Z depth ‖ record index + 1), 0 where no glyph was drawn. The resolve pass
// (antialias_resolve.frag) then casts the silhouette pixels again, exactly, with several
// shaded samples each, against the glyphs their 3×3 neighbourhood holds.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_atomic_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 8) buffer AaVisibility {
    uint64_t px[];
};

// Reversed-Z depths are ≥ 0, whose f32 bits order as the values do.
uint64_t aa_word(float depth, uint glyph) {
    return (uint64_t(floatBitsToUint(depth)) << 32) | uint64_t(glyph + 1u);
}
#endif  // COMMON_ANTIALIAS_GLSL

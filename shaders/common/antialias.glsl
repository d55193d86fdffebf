#ifndef COMMON_ANTIALIAS_GLSL
#define COMMON_ANTIALIAS_GLSL
// Antialiasing (README, "Effects"; engine: render::antialias). The glyph pass records per pixel
// the nearest glyph at the pixel centre, as the splat path does: a 64-bit atomicMax of
// (reversed-Z depth ‖ record index + 1), 0 where no glyph was drawn. Two compute passes
// follow: antialias_classify.comp lists the silhouette pixels (those whose 3×3 neighbourhood
// sees more than one glyph, or glyph and background), antialias_shade.comp casts each listed
// pixel again, exactly, with several shaded samples, against the glyphs its neighbourhood
// holds, and writes it into the colour target.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_shader_atomic_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 8) buffer AaVisibility {
    uint64_t px[];
};

// The same words, read as 32-bit halves: word i's glyph id (record + 1, 0: none) is w[2i]
// (little-endian, as every Vulkan device is), which halves the bytes a neighbourhood reads.
layout(buffer_reference, std430, buffer_reference_align = 8) readonly buffer AaIds {
    uint w[];
};

// The silhouette pixels of a frame (engine: render::antialias::SilhouetteList): the shading
// pass's VkDispatchIndirectCommand first (one group per 64 listed pixels, at most 65,535:
// the shading loops over the rest; fewer on a CPU driver), then how many are listed, then their pixel indices.
layout(buffer_reference, std430, buffer_reference_align = 16) buffer AaSilhouettes {
    uvec3 groups;
    uint count;
    uint px[];
};

// What the target showed before the glyphs were drawn (the slice underlay), RGBA8 per pixel
// (engine: render::antialias, `behind`; only for scenes with an underlay).
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer AaBehind {
    uint px[];
};

// Silhouette pixels each shading group takes at a time (the most groups counted: pushed).
const uint AA_GROUP = 64u;

// Pixels of a row each listing invocation takes (engine: render::antialias::RUN).
const uint AA_RUN = 8u;

// A cone's id carries this bit (its record index below it): the cones' records are their own
// buffer, and a cone is cast and shaded as one (engine: render::antialias, `cones`).
const uint AA_CONE = 0x80000000u;

// Reversed-Z depths are ≥ 0, whose f32 bits order as the values do.
uint64_t aa_word(float depth, uint glyph) {
    return (uint64_t(floatBitsToUint(depth)) << 32) | uint64_t(glyph + 1u);
}
#endif  // COMMON_ANTIALIAS_GLSL

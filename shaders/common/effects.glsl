#ifndef COMMON_EFFECTS_GLSL
#define COMMON_EFFECTS_GLSL
// Ambient occlusion and soft shadows (README, "Effects"; engine: scene::effects, which defines
// them): precomputed once per scene at (N + 1)² points of every glyph's surface
// (effect_maps.comp), read here by the glyph's shaders at the point they shade.
//
// A glyph's map: vertex (i, j), i, j in 0..=N, sits at octahedral coordinates (2i/N − 1,
// 2j/N − 1) of the unit-sphere frame's direction; both halves of an edge of the octahedral
// square name the same points, so bilinear interpolation is continuous across its folds. Each
// vertex is 16 bits: AO factor (low byte) and the visibility S of the light past the other
// glyphs (high byte), unorm. Word (i, j), i < N, holds vertices (i, j) and (i + 1, j): a
// lookup reads two words, one per row (per-lane loads are most of a lookup's cost on
// lavapipe; the pairs store each inner vertex twice). The buffer starts with EFFECT_MAPS_HEADER words: the light's
// direction (xyz, world) and the penumbra sharpness k, as f32 bits.
//
// A glyph's shadow on itself is exact per pixel instead: the glyph is convex, so along the
// light k·d/t is smallest as t → 0, where it is k·(n·L) (own_shadow). Maps interpolate only the
// slower shadows of the neighbours.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer EffectMaps {
    uint w[];
};

const uint EFFECT_MAPS_HEADER = 4u;

// How much of the shaded colour a full shadow takes away (engine: SHADOW_STRENGTH).
const float SHADOW_STRENGTH = 0.6;

// Octahedral coordinates in [−1, 1]² of a unit vector, and back.
vec2 oct_encode(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 e = n.xy;
    if (n.z < 0.0) e = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return e;
}
vec3 oct_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) n.xy = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return normalize(n);
}

// 32-bit words per glyph map of resolution n.
uint effect_map_words(uint n) {
    return n * (n + 1u);
}

// The two vertices of a word as (AO factor, S) each: xy the first, zw the second.
vec4 effect_pair(uint word) {
    return vec4(uvec4(word, word >> 8u, word >> 16u, word >> 24u) & 0xFFu) / 255.0;
}

// The light and k (the maps' header), read by the vertex stages.
vec4 effect_light(EffectMaps maps) {
    return vec4(uintBitsToFloat(maps.w[0]), uintBitsToFloat(maps.w[1]),
                uintBitsToFloat(maps.w[2]), uintBitsToFloat(maps.w[3]));
}

// The glyph's shadow on itself at unit normal n (glyph frame), the light `light_local` (xyz,
// glyph frame; w: k).
float own_shadow(vec3 n, vec4 light_local) {
    return clamp(light_local.w * dot(n, light_local.xyz), 0.0, 1.0);
}

// The colour factor at unit-frame direction u (any length: the octahedral map divides by its
// L1 norm) of glyph g with unit normal n (glyph frame;
// AO and/or shadows as `ao`, `shadows` say), the map bilinear between the four vertices
// around u.
float effect_factor(EffectMaps maps, uint n, uint g, vec3 u, vec3 normal, vec4 light_local,
                    bool ao, bool shadows) {
    vec2 c = (oct_encode(u) * 0.5 + 0.5) * float(n);
    vec2 cell = min(floor(c), vec2(float(n - 1u)));
    vec2 f = clamp(c - cell, 0.0, 1.0);
    uint i = uint(cell.x), j = uint(cell.y);
    uint word = EFFECT_MAPS_HEADER + g * effect_map_words(n) + j * n + i;
    vec4 row0 = effect_pair(maps.w[word]);
    vec4 row1 = effect_pair(maps.w[word + n]);
    vec2 v = mix(mix(row0.xy, row0.zw, f.x), mix(row1.xy, row1.zw, f.x), f.y);
    float factor = 1.0;
    if (ao) factor *= v.x;
    if (shadows) factor *= 1.0 - SHADOW_STRENGTH * (1.0 - min(v.y, own_shadow(normal, light_local)));
    return factor;
}
// effect_factor with the effects the pipeline was built for (EFFECT_AO, EFFECT_SHADOWS);
// `light_local` is read only with shadows.
float pipeline_effect_factor(EffectMaps maps, uint n, uint g, vec3 u, vec3 normal,
                             vec4 light_local) {
#ifdef EFFECT_AO
    const bool ao = true;
#else
    const bool ao = false;
#endif
#ifdef EFFECT_SHADOWS
    const bool shadows = true;
#else
    const bool shadows = false;
#endif
    return effect_factor(maps, n, g, u, normal, light_local, ao, shadows);
}
#endif  // COMMON_EFFECTS_GLSL

// Push constants shared by every glyph pipeline (engine: scene::camera::FrameConstants).
// Positions are relative to the scene origin chosen on the CPU in f64, so scenes far from the
// world origin keep f32 precision near the camera.
#include "common/config.glsl"
#if defined(SPLAT_PARAMS) || defined(PULLED_RECORDS)
#include "common/glyph.glsl"
#include "common/splat.glsl"
#endif
#ifdef EFFECT_MAPS
#include "common/effects.glsl"
#endif
#ifdef EFFECT_AA
#include "common/antialias.glsl"
#endif
#if defined(EFFECT_MAPS) || defined(EFFECT_AA)
#define GLYPH_INDEX 1  // the glyph's record index reaches the fragment (v_glyph)
#endif
#ifdef AA_COVERAGE
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
// Antialiasing by coverage's copy of the depth the glyph pass drew (engine:
// render::edge_blend), which the edge pass tests its fragments against exactly.
layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer EdgeDepth {
    float px[];
};
#endif
layout(push_constant) uniform Frame {
    mat4 view_proj;   // reversed-Z: depth = near / view depth (orthographic: see ortho_depth)
    vec4 eye_near;    // xyz eye, w near-plane distance
    vec3 forward;     // unit view direction
    float pixels_per_unit;  // pixels per world unit at distance 1 along it
    vec4 background;  // rgb background colour; with effects, w: effect_map_resolution() and
                      // effect_target_width() as u32 bits
#ifdef SPLAT_PARAMS
    Instances splat_instances;  // the compute visibility path's records
    RasterList splat_raster;    // and the glyphs it left to the raster half (and the effects')
#elif defined(EFFECT_MAPS) || defined(EFFECT_AA) || defined(AA_COVERAGE)
    // engine: render::effect_maps::EffectFrameConstants
#ifdef EFFECT_MAPS
    EffectMaps effect_maps;     // every glyph's AO/shadow map (engine: render::effect_maps)
#else
    uint64_t no_effect_maps;
#endif
#ifdef EFFECT_AA
    AaVisibility aa_vis;        // nearest glyph per pixel (engine: render::antialias)
#elif defined(AA_EDGE)
    EdgeDepth edge_depth;       // the depth drawn (engine: render::edge_blend)
#elif defined(PULLED_RECORDS)
    Instances glyph_records;    // the quads' records, pulled by the vertex shader (the push
                                // constants are full: the slot no visibility words need)
#else
    uint64_t no_aa_vis;
#endif
#endif
#if defined(PULLED_RECORDS) && !(defined(EFFECT_MAPS) || defined(EFFECT_AA) || defined(AA_COVERAGE))
    Instances glyph_records;    // the quads' records, pulled by the vertex shader
#endif
} frame;

#ifdef EFFECT_MAPS
// Every glyph's AO/shadow map: in the push constants, or for the splat's raster half (whose
// push constants are full) in its list's header.
EffectMaps frame_effect_maps() {
#ifdef SPLAT_PARAMS
    return EffectMaps(packUint2x32(frame.splat_raster.effect_maps));
#else
    return frame.effect_maps;
#endif
}
#endif

#ifdef EFFECT_AA
// Antialiasing's visibility words: in the push constants, or in the splat's list header.
AaVisibility frame_aa_vis() {
#ifdef SPLAT_PARAMS
    return AaVisibility(packUint2x32(frame.splat_raster.aa_words));
#else
    return frame.aa_vis;
#endif
}
#endif

#if defined(EFFECT_MAPS) || defined(EFFECT_AA) || defined(AA_COVERAGE)
// The effect maps' resolution N.
uint effect_map_resolution() {
    return floatBitsToUint(frame.background.w) & 0xFFu;
}
// The target's width in pixels (the visibility words' row length).
uint effect_target_width() {
    return floatBitsToUint(frame.background.w) >> 8u;
}
#endif

// Whether a glyph's proxy box (half size `half_size` about the glyph, whose frame sees the eye
// at `eye_local` and the view direction as `forward_local`) must be drawn inside out, its far
// faces facing the eye: perspective, the eye inside the box or within the near distance of
// it; orthographic, the near plane (through the eye's plane, parallel to it) cutting the box.
bool box_cut_by_near_plane(vec3 eye_local, vec3 half_size, vec3 forward_local) {
    if (ORTHOGRAPHIC == 1u) {
        return -dot(eye_local, forward_local) - dot(half_size, abs(forward_local))
               <= frame.eye_near.w * 1.001;
    }
    return all(lessThan(abs(eye_local), half_size + vec3(frame.eye_near.w)));
}

// Largest radius of a glyph on screen, in pixels (level of detail): at its distance from the
// eye, or (orthographic) the same at every depth.
float size_on_screen_px(vec3 radii, vec3 eye_local) {
    float r = max(max(radii.x, radii.y), radii.z);
    if (ORTHOGRAPHIC == 1u) return r * frame.pixels_per_unit;
    return r * frame.pixels_per_unit / max(length(eye_local), 1e-30);
}

// Orthographic reversed-Z depth of view depth z, for this frame (config.glsl).
float ortho_depth(float z) {
    return ortho_depth_of(frame.view_proj, frame.eye_near.xyz, frame.forward, z);
}


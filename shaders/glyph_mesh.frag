#version 450
// Shading of polygon glyphs with the interpolated normal; depth from the rasterizer. With
// EFFECT_MAPS the glyph's ambient occlusion and/or shadow at the interpolated unit-sphere point
// (effects.glsl), as the SDF glyphs apply them at their hit (box_ray.glsl, apply_effects).
#include "common/frame.glsl"
#include "common/shading.glsl"

layout(location = 0) in vec3 v_position;
layout(location = 1) in vec3 v_normal;
layout(location = 2) flat in vec3 v_color;
layout(location = 3) flat in float v_size;
#ifdef EFFECT_MAPS
layout(location = 4) in vec3 v_unit;
layout(location = 5) in vec3 v_normal_local;
layout(location = 11) flat in uint v_glyph;
#ifdef EFFECT_SHADOWS
layout(location = 12) flat in vec4 v_light_local;
#endif
#endif

layout(location = 0) out vec4 out_color;
#ifdef DEBUG_OUTPUTS
layout(location = 1) out vec4 out_debug;  // see debug_output() (no marching: 0 steps)
#endif

void main() {
    // Towards the eye; orthographic: against the view direction everywhere.
    vec3 v = ORTHOGRAPHIC == 1u ? -frame.forward : normalize(frame.eye_near.xyz - v_position);
    vec3 color = shade(v_color, normalize(v_normal), v);
#ifdef EFFECT_MAPS
#ifdef EFFECT_SHADOWS
    vec4 light = v_light_local;
#else
    vec4 light = vec4(0.0);
#endif
    float f = pipeline_effect_factor(frame_effect_maps(), effect_map_resolution(), v_glyph,
                                     v_unit, normalize(v_normal_local), light);
    color = distinct_from_background(color * f);
#endif
    out_color = vec4(color, 1.0);
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(v_normal), 0.0, v_size);
#endif
}

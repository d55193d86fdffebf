// Push constants shared by every glyph pipeline (engine: scene::camera::FrameConstants).
// Positions are relative to the scene origin chosen on the CPU in f64, so scenes far from the
// world origin keep f32 precision near the camera.
#ifdef SPLAT_PARAMS
#include "common/glyph.glsl"
#include "common/splat.glsl"
#endif
layout(push_constant) uniform Frame {
    mat4 view_proj;   // reversed-Z, infinite far plane: depth = near / view distance
    vec4 eye_near;    // xyz eye, w near-plane distance
    vec3 forward;     // unit view direction
    float pixels_per_unit;  // pixels per world unit at distance 1 along it
    vec4 background;  // rgb background colour
#ifdef SPLAT_PARAMS
    Instances splat_instances;  // the compute visibility path's records
    RasterList splat_raster;    // and the glyphs it left to the raster half
#endif
} frame;

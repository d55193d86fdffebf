// Push constants shared by every glyph pipeline (engine: scene::camera::FrameConstants).
// Positions are relative to the scene origin chosen on the CPU in f64, so scenes far from the
// world origin keep f32 precision near the camera.
#include "common/config.glsl"
#ifdef SPLAT_PARAMS
#include "common/glyph.glsl"
#include "common/splat.glsl"
#endif
layout(push_constant) uniform Frame {
    mat4 view_proj;   // reversed-Z: depth = near / view depth (orthographic: see ortho_depth)
    vec4 eye_near;    // xyz eye, w near-plane distance
    vec3 forward;     // unit view direction
    float pixels_per_unit;  // pixels per world unit at distance 1 along it
    vec4 background;  // rgb background colour
#ifdef SPLAT_PARAMS
    Instances splat_instances;  // the compute visibility path's records
    RasterList splat_raster;    // and the glyphs it left to the raster half
#endif
} frame;

// Orthographic reversed-Z depth of view depth z (engine: scene::camera::DepthMap):
// (far − z)/(far − near), read from the matrix's depth row a·(p − eye) + b with a = −f/(far − near).
float ortho_depth(float z) {
    vec4 row2 = vec4(frame.view_proj[0][2], frame.view_proj[1][2], frame.view_proj[2][2],
                     frame.view_proj[3][2]);
    return dot(row2.xyz, frame.forward) * z + dot(row2.xyz, frame.eye_near.xyz) + row2.w;
}


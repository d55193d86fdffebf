#version 450
// Shading of polygon glyphs with the interpolated normal; depth from the rasterizer.
#include "common/frame.glsl"
#include "common/shading.glsl"

layout(location = 0) in vec3 v_position;
layout(location = 1) in vec3 v_normal;
layout(location = 2) flat in vec3 v_color;
layout(location = 3) flat in float v_size;

layout(location = 0) out vec4 out_color;
#ifdef DEBUG_OUTPUTS
layout(location = 1) out vec4 out_debug;  // see debug_output() (no marching: 0 steps)
#endif

void main() {
    // Towards the eye; orthographic: against the view direction everywhere.
    vec3 v = ORTHOGRAPHIC == 1u ? -frame.forward : normalize(frame.eye_near.xyz - v_position);
    out_color = vec4(shade(v_color, normalize(v_normal), v), 1.0);
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(v_normal), 0.0, v_size);
#endif
}

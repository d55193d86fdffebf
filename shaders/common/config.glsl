#ifndef COMMON_CONFIG_GLSL
#define COMMON_CONFIG_GLSL
// Constants shared by several shaders, defined once (niagara's config.h is the model).

// Each glyph's proxy box is its radii times this: a margin so that the box's faces never cut
// the surface through rounding (the vertex stage, the ray's box entry in the fragment and
// compute stages, and the occlusion test's bounding sphere all use the same box).
const float BOX_MARGIN = 1.02;

// Compute work groups are dispatched in rows of at most 65,535 (every device's limit per
// dimension; engine: vk::command::dispatch): the linear number of this group.
#define LINEAR_GROUP (gl_WorkGroupID.x + gl_WorkGroupID.y * 65535u)

// 1: the camera is orthographic (engine: vk::pipeline::ORTHOGRAPHIC_CONSTANT_ID, the camera
// contract in scene::camera): every pixel's ray has the view direction and starts on the eye's
// plane, and depth is affine in the view depth. A specialisation constant, so a perspective
// pipeline compiles to the same code as before the orthographic camera existed.
layout(constant_id = 100) const uint ORTHOGRAPHIC = 0u;

// Orthographic reversed-Z depth of view depth z (engine: scene::camera::DepthMap):
// (far − z)/(far − near), read from the view-projection `vp`'s depth row a·p + b (a = −f/(far −
// near)), with the eye and the unit view direction f as the frame gives them.
float ortho_depth_of(mat4 vp, vec3 eye, vec3 f, float z) {
    vec4 row2 = vec4(vp[0][2], vp[1][2], vp[2][2], vp[3][2]);
    return dot(row2.xyz, f) * z + dot(row2.xyz, eye) + row2.w;
}

#endif

#ifndef COMMON_CONFIG_GLSL
#define COMMON_CONFIG_GLSL
// Constants shared by several shaders, defined once (niagara's config.h is the model).

// Each glyph's proxy box is its radii times this: a margin so that the box's faces never cut
// the surface through rounding (the vertex stage, the ray's box entry in the fragment and
// compute stages, and the occlusion test's bounding sphere all use the same box).
const float BOX_MARGIN = 1.02;

#endif

#version 450
// Polygon glyphs: a shared unit-sphere mesh mapped through each glyph's axes and radii.
#include "common/frame.glsl"
#include "common/glyph.glsl"

layout(location = 0) in vec3 in_vertex;   // unit sphere vertex (= its normal)
layout(location = 1) in vec3 in_center;
layout(location = 2) in float in_radius;
layout(location = 3) in uvec2 in_ratios;
layout(location = 4) in uvec2 in_rotation;
layout(location = 5) in vec4 in_color;
#ifdef LISTED_ORIGINS
// Occlusion culling's draw list holds copies of the records: each one's own index beside it
// (engine: render::occlusion, `origins`), for its effect map.
layout(location = 6) in uint in_record;
#endif

layout(location = 0) out vec3 v_position;  // world, relative to the scene origin
layout(location = 1) out vec3 v_normal;
layout(location = 2) flat out vec3 v_color;
layout(location = 3) flat out float v_size;  // largest radius
#ifdef EFFECT_MAPS
layout(location = 4) out vec3 v_unit;          // the unit-sphere point: the map's direction
layout(location = 5) out vec3 v_normal_local;  // the glyph-frame normal Λ⁻¹·unit
layout(location = 11) flat out uint v_glyph;   // the record's index: its effect map
#ifdef EFFECT_SHADOWS
layout(location = 12) flat out vec4 v_light_local;  // the light, glyph frame (w: penumbra k)
#endif
#endif

void main() {
    mat3 R = rotation_matrix(unpack_rotation(in_rotation));
    vec3 in_radii = unpack_radii(in_radius, in_ratios);
    vec3 world = in_center + R * (in_radii * in_vertex);
    v_position = world;
    // Normals transform by the inverse transpose of R·Λ, which is R·Λ⁻¹.
    v_normal = R * (in_vertex / in_radii);
    v_color = in_color.rgb;
    v_size = in_radius;
#ifdef EFFECT_MAPS
    v_unit = in_vertex;
    v_normal_local = in_vertex / in_radii;
#ifdef LISTED_ORIGINS
    v_glyph = in_record;
#else
    v_glyph = gl_InstanceIndex;
#endif
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(frame_effect_maps());
    v_light_local = vec4(transpose(R) * light.xyz, light.w);
#endif
#endif
    gl_Position = frame.view_proj * vec4(world, 1.0);
}

#version 450
// Box proxy of one uncertainty cone: the cube of half-size s that clips the double cone,
// oriented with the glyph frame (local y = cone axis). Same outputs as ellipsoid_box.vert, so
// the fragment side shares common/box_ray.glsl.
#include "common/config.glsl"
#include "common/frame.glsl"
#include "common/glyph.glsl"

layout(location = 0) in vec3 in_center;
layout(location = 1) in float in_half_size;
layout(location = 2) in uvec2 in_rotation;
layout(location = 3) in float in_half_angle;
layout(location = 4) in vec4 in_color;

layout(location = 0) out vec3 v_local;
layout(location = 1) flat out vec3 v_eye_local;
layout(location = 2) flat out vec3 v_radii;
layout(location = 3) flat out vec3 v_color;
layout(location = 4) flat out vec3 v_forward_local;
layout(location = 5) flat out uint v_inside;
#ifdef DEBUG_OUTPUTS
layout(location = 6) flat out mat3 v_to_world;
#endif
layout(location = 9) flat out vec2 v_cone;  // cos θ, sin θ
#ifdef GLYPH_INDEX
// Antialiasing's id of the cone (common/antialias.glsl): its record index with AA_CONE set.
layout(location = 11) flat out uint v_glyph;
#endif
#ifdef EFFECT_SHADOWS
layout(location = 12) flat out vec4 v_light_local;  // the light, cone frame (w: penumbra k)
#endif
#ifdef EFFECT_MAPS
layout(location = 13) flat out uint v_map;  // the cone's effect map (after the ellipsoids')
#endif

void main() {
    mat3 R = rotation_matrix(unpack_rotation(in_rotation));
    vec3 half_size = vec3(in_half_size * BOX_MARGIN);
    mat3 Rt = transpose(R);
    vec3 eye_local = Rt * (frame.eye_near.xyz - in_center);
    vec3 corner = vec3(gl_VertexIndex & 1, (gl_VertexIndex >> 1) & 1, (gl_VertexIndex >> 2) & 1)
                  * 2.0 - 1.0;
    // Eye inside (or within the near distance of) the box: mirror it (see ellipsoid_box.vert).
    vec3 forward_local = Rt * frame.forward.xyz;
    bool inside = box_cut_by_near_plane(eye_local, half_size, forward_local);
    if (inside) corner = -corner;
    vec3 local = corner * half_size;
    v_local = local;
    v_eye_local = eye_local;
    v_radii = vec3(in_half_size);
    v_color = in_color.rgb;
    v_forward_local = forward_local;
    v_inside = inside ? 1u : 0u;
#ifdef DEBUG_OUTPUTS
    v_to_world = R;
#endif
    v_cone = vec2(cos(in_half_angle), sin(in_half_angle));
#ifdef GLYPH_INDEX
#ifdef EFFECT_AA
    v_glyph = uint(gl_InstanceIndex) | AA_CONE;
#else
    v_glyph = uint(gl_InstanceIndex);  // unread: the map is v_map
#endif
#endif
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(frame_effect_maps());
    v_light_local = vec4(Rt * light.xyz, light.w);
#endif
#ifdef EFFECT_MAPS
    v_map = effect_cone_base(frame_effect_maps()) + uint(gl_InstanceIndex);
#endif
    gl_Position = frame.view_proj * vec4(in_center + R * local, 1.0);
}

#version 450
// Box proxy of one ellipsoid: 8 corners (index buffer of 12 triangles), oriented and sized to
// the glyph so few empty pixels are covered. Everything per glyph that the fragment shader
// needs is computed here once and passed flat, so fragments do no per-glyph set-up.
#include "common/config.glsl"
#include "common/glyph.glsl"
#if defined(LISTED_INSTANCES) || defined(PULLED_RECORDS)
// The raster half of the `splat` hybrid: instance i is glyph list[i] of the records buffer,
// as the splat pass listed it. Pulled records: vertex v is corner v mod 8 of glyph v / 8
// (many boxes per draw: a CPU driver runs its draw set-up once per instance).
#include "common/frame.glsl"
vec3 in_center;
float in_radius;
uvec2 in_ratios;
uvec2 in_rotation;
vec4 in_color;
#else
#include "common/frame.glsl"
layout(location = 0) in vec3 in_center;
layout(location = 1) in float in_radius;
layout(location = 2) in uvec2 in_ratios;
layout(location = 3) in uvec2 in_rotation;
layout(location = 4) in vec4 in_color;
#endif
#ifdef LISTED_ORIGINS
// Occlusion culling's draw list holds copies of the records: each one's own index beside it
// (engine: render::occlusion, `origins`), for its effect map and its antialiasing id.
layout(location = 5) in uint in_record;
#endif

#ifdef AA_COVERAGE
#include "common/screen_ellipse.glsl"
#endif
layout(location = 0) out vec3 v_local;
layout(location = 1) flat out vec3 v_eye_local;
layout(location = 2) flat out vec3 v_radii;
layout(location = 3) flat out vec3 v_color;
layout(location = 4) flat out vec3 v_forward_local;
layout(location = 5) flat out uint v_inside;
layout(location = 10) flat out float v_size_px;
#ifdef GLYPH_INDEX
layout(location = 11) flat out uint v_glyph;  // the record's index: its effect map, its id
#endif
#ifdef EFFECT_SHADOWS
layout(location = 12) flat out vec4 v_light_local;  // the light, glyph frame (w: penumbra k)
#endif  // largest radius on screen, pixels
#ifdef DEBUG_OUTPUTS
layout(location = 6) flat out mat3 v_to_world;  // glyph frame -> world, for debug normals
#endif

// The box is BOX_MARGIN (common/config.glsl) larger than the glyph, so the silhouette never
// touches its edges.
void main() {
#ifdef LISTED_INSTANCES
    InstanceRecord record = frame.splat_instances.g[frame.splat_raster.list[gl_InstanceIndex]];
#elif defined(PULLED_RECORDS)
    uint glyph_index = uint(gl_VertexIndex) >> 3;
    InstanceRecord record = frame.glyph_records.g[glyph_index];
#endif
#if defined(LISTED_INSTANCES) || defined(PULLED_RECORDS)
    in_center = record.center;
    in_radius = record.radius;
    in_ratios = uvec2(record.ratios & 0xFFFFu, record.ratios >> 16);
    in_rotation = uvec2(record.rot_lo, record.rot_hi);
    in_color = unpackUnorm4x8(record.color);
#endif
    mat3 R = rotation_matrix(unpack_rotation(in_rotation));
    vec3 radii = unpack_radii(in_radius, in_ratios);
    vec3 half_size = radii * BOX_MARGIN;
    mat3 Rt = transpose(R);
    vec3 eye_local = Rt * (frame.eye_near.xyz - in_center);
    // Corner from the index: bit 0 = x, bit 1 = y, bit 2 = z.
    vec3 corner = vec3(gl_VertexIndex & 1, (gl_VertexIndex >> 1) & 1, (gl_VertexIndex >> 2) & 1)
                  * 2.0 - 1.0;
    // With the eye inside the box (or so close that the near plane cuts its front faces) the
    // front faces are behind the eye. Mirroring every corner through the centre turns the box
    // inside out: the far faces then face the eye and survive back-face culling.
    // Orthographic: the same wherever the near plane cuts the box.
    vec3 forward_local = Rt * frame.forward.xyz;
    bool inside = box_cut_by_near_plane(eye_local, half_size, forward_local);
    if (inside) corner = -corner;
    vec3 local = corner * half_size;
    v_local = local;
    v_eye_local = eye_local;
    v_radii = radii;
    v_color = in_color.rgb;
    v_forward_local = forward_local;
    v_inside = inside ? 1u : 0u;
    v_size_px = size_on_screen_px(radii, eye_local);
#ifdef GLYPH_INDEX
#if defined(LISTED_ORIGINS)
    v_glyph = in_record;
#elif defined(LISTED_INSTANCES)
    v_glyph = frame.splat_raster.list[gl_InstanceIndex];  // the record listed, not the slot
#elif defined(PULLED_RECORDS)
    v_glyph = glyph_index;
#else
    v_glyph = gl_InstanceIndex;
#endif
#endif
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(frame_effect_maps());
    v_light_local = vec4(transpose(R) * light.xyz, light.w);
#endif
#ifdef DEBUG_OUTPUTS
    v_to_world = R;
#endif
    gl_Position = frame.view_proj * vec4(in_center + R * local, 1.0);
#ifdef AA_COVERAGE
    set_coverage_outputs(screen_ellipse(in_center, R, radii), gl_Position);
#endif
}

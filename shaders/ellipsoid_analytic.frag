#version 450
// Exact ray–ellipsoid intersection inside the same box proxies: the ray is mapped by Λ⁻¹ into
// the unit-sphere frame and one quadratic is solved in a numerically stable form. No marching
// error; this is also the engine's ground truth on the device. The quadratic is solved about
// the ray's point of closest approach to the centre (Haines et al., Ray Tracing Gems 2019), which
// keeps thin glyphs (radius ratios of 1e7) free of the cancellation in b² − ac.
#include "common/frame.glsl"
#include "common/shading.glsl"
#include "common/box_ray.glsl"
#ifdef AA_COVERAGE
#include "common/coverage.glsl"
#endif

layout(location = 0) out vec4 out_color;

#ifdef AA_ONE_PASS
// Antialiasing by coverage in one pass (quads): inside pixels opaque, as without
// antialiasing; edge pixels (partly covered) the glyph at their covered part's centroid, at
// alpha = coverage. One intersection for both, without branches (a CPU rasterizer runs every
// branch for every pixel).
void one_pass_main() {
    PixelSilhouette sil = pixel_silhouette();
    vec2 cover = pixel_coverage(sil);
    bool edge = v_whole == 0u && !pixel_inside(sil, 0.0);
    if (edge && !(cover.x > 0.0)) discard;
    // The ray through the pixel's centre, or an edge pixel's covered part's centroid: its
    // point on the quad's plane (the centre's, when not drawn whole) moved by the centroid's
    // offset, and its direction scaled to a unit forward component.
    vec2 offset = edge ? cover.y * sil.normal : vec2(0.0);
    cover.x = edge ? cover.x : 1.0;
    vec3 f = v_forward_local;
    vec3 start = v_local + offset.x * v_pixel_dx + offset.y * v_pixel_dy;
    float z_start = dot(start - v_eye_local, f);  // its view depth
    vec3 dir = ORTHOGRAPHIC == 1u ? f : (start - v_eye_local) / z_start;
    vec3 inv_r = 1.0 / v_radii;
    vec3 o = start * inv_r;
    vec3 d = dir * inv_r;
    float a = dot(d, d);
    float s_closest = -dot(o, d) / a;
    vec3 foot = o + s_closest * d;
    float h2 = 1.0 - dot(foot, foot);
    if (h2 < 0.0 && !edge) discard;
    float half_chord = sqrt(max(h2, 0.0) / a);
    float s_near = s_closest - half_chord, s_far = s_closest + half_chord;
    // s in view depth from the start (dir has a unit forward component): from outside the
    // entry, from inside (eye within the glyph) the exit, in front of the near plane.
    float near = frame.eye_near.w;
    float s = (z_start + s_near >= near || edge) ? s_near : s_far;
    if (z_start + s < near && !edge) discard;
    vec3 u = o + s * d;
    u /= max(length(u), 1.0);
    vec3 n = normalize(u * inv_r);
    vec3 color = shade(v_color, n, -normalize(dir));
#ifdef EFFECT_MAPS
    color = apply_effects(color, v_glyph, u, n);
#endif
    float alpha = clamp(cover.x, 0.0, 1.0);
    out_color = vec4(color * alpha, alpha);  // premultiplied (vk::pipeline's blending)
    float view_depth = edge ? dot(u * v_radii - v_eye_local, f) : z_start + s;
    gl_FragDepth = view_depth_depth(view_depth);
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(v_to_world * n), 0.0, max(max(v_radii.x, v_radii.y), v_radii.z));
#endif
}
#endif

void main() {
#ifdef AA_COVERAGE
    // Antialiasing by coverage (common/coverage.glsl). In boxes only the pixels the glyph
    // covers wholly are drawn here, its edge pixels by the edge pass; quads draw both.
#ifdef AA_ONE_PASS
    one_pass_main();
    return;
#else
    if (v_whole == 0u && !pixel_inside(pixel_silhouette(), 0.0)) discard;
#endif
#endif
    BoxRay ray = box_ray();
    vec3 inv_r = 1.0 / v_radii;
    // Unit-sphere frame: o + s·d with s measured in the same units as t (world distance).
    vec3 o = ray.start * inv_r;
    vec3 d = ray.dir * inv_r;
    float a = dot(d, d);
    float s_closest = -dot(o, d) / a;
    vec3 foot = o + s_closest * d;
    float h2 = 1.0 - dot(foot, foot);
    if (h2 < 0.0) discard;
    float half_chord = sqrt(h2 / a);
    float s_near = s_closest - half_chord, s_far = s_closest + half_chord;
    // From outside take the entry; from inside (eye within the glyph) the exit.
    float s = (s_near >= 0.0) ? s_near : s_far;
    if (s < 0.0) discard;
    vec3 p = ray.start + s * ray.dir;
    vec3 n = p * inv_r * inv_r;  // normal: inverse transpose of Λ applied to the sphere's
    vec3 color = shade(v_color, normalize(n), -ray.dir);
#ifdef EFFECT_MAPS
    color = apply_effects(color, v_glyph, p * inv_r, normalize(n));
#endif
    out_color = vec4(color, 1.0);
    float depth = ray_depth(ray, ray.t_start + s);
    gl_FragDepth = depth;
#ifdef EFFECT_AA
    aa_record(depth);
#endif
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(v_to_world * n), 0.0, max(max(v_radii.x, v_radii.y), v_radii.z));
#endif
}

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

void main() {
#ifdef AA_COVERAGE
    // Antialiasing by coverage: only the pixels the glyph covers wholly are drawn here; its
    // edge pixels are the edge pass's (common/coverage.glsl).
    if (v_whole == 0u && !pixel_inside(pixel_silhouette(), 0.0)) discard;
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

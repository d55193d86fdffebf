#version 450
// Antialiasing by coverage where two glyphs cut each other (engine: render::crossings; README,
// "Antialiasing"). Drawn after the glyph pass, one quad per pair over the outline of the
// glyph drawn (this one, the v_ inputs) with the other (v_partner_*) in this glyph's frame.
// Both are intersected exactly along the pixel centre's ray and the rays half a pixel along
// each screen axis: the difference of their view depths, linear across the pixel, is zero on
// the line where the surfaces meet. The glyph behind at the centre is in front on one side of
// it: that part's area (a half-plane's coverage of the pixel square, common/coverage.glsl)
// is the glyph behind shaded once, exactly, at the part's centroid, blended over what the
// glyph pass drew there, which is the glyph in front (premultiplied "over": the result is
// the two glyphs weighted by their parts). Pixels where either glyph misses one of the rays
// (near its silhouette, which its own coverage handles) are left as they are.
#include "common/frame.glsl"
#include "common/shading.glsl"

layout(location = 0) in vec3 v_local;            // the pixel's ray meets the quad's plane here
layout(location = 1) flat in vec3 v_eye_local;
layout(location = 2) flat in vec3 v_radii;
layout(location = 3) flat in vec3 v_color;
layout(location = 4) flat in vec3 v_forward_local;
layout(location = 5) flat in uint v_inside;      // 1: the quad cut by the near plane
#ifdef GLYPH_INDEX
layout(location = 11) flat in uint v_glyph;
#endif
#ifdef EFFECT_SHADOWS
layout(location = 12) flat in vec4 v_light_local;
#endif
layout(location = 18) flat in vec3 v_partner_center;
layout(location = 19) flat in vec3 v_partner_radii;
layout(location = 20) flat in vec3 v_partner_color;
layout(location = 21) flat in mat3 v_partner_to_local;
layout(location = 24) flat in uint v_partner_glyph;
#include "common/coverage.glsl"  // after the inputs its helpers read

// Tested early, at the quad's depth: the crossing box's nearest (ellipsoid_quad.vert), so
// that the pixels where what is drawn lies in front of the whole crossing are not shaded.
layout(early_fragment_tests) in;

layout(location = 0) out vec4 out_color;
#ifdef DEBUG_OUTPUTS
layout(location = 1) out vec4 out_debug;  // alpha 0: the overlay keeps the glyph pass's
#endif

const float NO_HIT = 1e30;

// The ray's entry into the ellipsoid of `radii` (its frame: o, d), in units of the ray's
// parameter; NO_HIT where it misses. Solved about the point of closest approach, as
// ellipsoid_analytic.frag.
float entry(vec3 o, vec3 d, vec3 radii) {
    vec3 inv_r = 1.0 / radii;
    o *= inv_r;
    d *= inv_r;
    float a = dot(d, d);
    float s_closest = -dot(o, d) / a;
    vec3 foot = o + s_closest * d;
    float h2 = 1.0 - dot(foot, foot);
    return h2 < 0.0 ? NO_HIT : s_closest - sqrt(h2 / a);
}

// The pixel's ray offset by `px` pixels (screen axes of the outline's v_rel): its start on
// the quad's plane, its direction with a unit forward component, and the start's view depth.
void pixel_ray(vec2 px, out vec3 start, out vec3 dir, out float z_start) {
    vec3 f = v_forward_local;
    // v_pixel_dx, v_pixel_dy step on the plane through the glyph's centre; the quad's lies at
    // the crossing box's nearest depth, where perspective makes the step smaller by the ratio
    // of the two view depths.
    float scale = ORTHOGRAPHIC == 1u ? 1.0
                                     : dot(v_local - v_eye_local, f) / -dot(v_eye_local, f);
    start = v_local + scale * (px.x * v_pixel_dx + px.y * v_pixel_dy);
    z_start = dot(start - v_eye_local, f);
    dir = ORTHOGRAPHIC == 1u ? f : (start - v_eye_local) / z_start;
}

// View depths of this glyph's and the partner's entries along a ray (NO_HIT: missed, or the
// entry in front of the near plane).
vec2 entries(vec3 start, vec3 dir, float z_start) {
    mat3 to_partner = transpose(v_partner_to_local);
    float s_self = entry(start, dir, v_radii);
    float s_other = entry(to_partner * (start - v_partner_center), to_partner * dir,
                          v_partner_radii);
    vec2 z = z_start + vec2(s_self, s_other);
    float near = frame.eye_near.w;
    return vec2(s_self < NO_HIT && z.x >= near ? z.x : NO_HIT,
                s_other < NO_HIT && z.y >= near ? z.y : NO_HIT);
}

void main() {
    vec3 start0, dir0, start1, dir1, start2, dir2;
    float z0, z1, z2;
    pixel_ray(vec2(0.0), start0, dir0, z0);
    pixel_ray(vec2(0.5, 0.0), start1, dir1, z1);
    pixel_ray(vec2(0.0, 0.5), start2, dir2, z2);
    vec2 e0 = entries(start0, dir0, z0);
    vec2 e1 = entries(start1, dir1, z1);
    vec2 e2 = entries(start2, dir2, z2);
    bool all_hit = max(max(max(e0.x, e0.y), max(e1.x, e1.y)), max(e2.x, e2.y)) < NO_HIT;
    // This glyph's depth minus the partner's, across the pixel (per pixel along each axis);
    // where either misses a ray, values that keep the arithmetic below finite (the fragment
    // then writes alpha 0: NaN times 0 would still be NaN).
    float d0 = e0.x - e0.y;
    vec2 g = 2.0 * vec2(e1.x - e1.y - d0, e2.x - e2.y - d0);
    float g_len = length(g);
    bool usable = all_hit && v_whole == 0u && v_inside == 0u && g_len > 0.0 && g_len < 1e30;
    d0 = usable ? d0 : 1e3;
    g = usable ? g : vec2(1.0, 0.0);
    g_len = usable ? g_len : 1.0;
    bool self_behind = d0 > 0.0;
    // The part where the glyph behind at the centre is in front: the half-plane beyond the
    // line d = 0 on the side where d changes sign, as a slab of unbounded width.
    PixelSilhouette part;
    part.normal = (self_behind ? 1.0 : -1.0) * g / g_len;
    part.dist = abs(d0) / g_len;
    part.width = 1e6;
    part.curvature = 0.0;
    part.along = 0.0;
    vec2 cover = pixel_coverage(part);
    float alpha = usable ? clamp(cover.x, 0.0, 1.0) : 0.0;

    // The glyph behind, shaded at its part's centroid (or, should its ray miss it there, at
    // the centre).
    vec3 start, dir;
    float z;
    pixel_ray(cover.y * part.normal, start, dir, z);
    mat3 to_partner = transpose(v_partner_to_local);
    vec3 o = self_behind ? start : to_partner * (start - v_partner_center);
    vec3 d = self_behind ? dir : to_partner * dir;
    vec3 radii = self_behind ? v_radii : v_partner_radii;
    float s = entry(o, d, radii);
    if (!(s < NO_HIT)) {
        o = self_behind ? start0 : to_partner * (start0 - v_partner_center);
        d = self_behind ? dir0 : to_partner * dir0;
        s = entry(o, d, radii);
    }
    vec3 u = (o + (s < NO_HIT ? s : 0.0) * d) / radii;
    u /= max(length(u), 1.0);
    vec3 n = normalize(u / radii);  // that glyph's frame
    vec3 base = self_behind ? v_color : v_partner_color;
    vec3 color = shade(base, n, -normalize(d));
#ifdef EFFECT_MAPS
    uint glyph = self_behind ? v_glyph : v_partner_glyph;
#ifdef EFFECT_SHADOWS
    vec4 light = vec4(self_behind ? v_light_local.xyz : to_partner * v_light_local.xyz,
                      v_light_local.w);
#else
    vec4 light = vec4(0.0);
#endif
    float factor = pipeline_effect_factor(frame_effect_maps(), effect_map_resolution(), glyph,
                                          u, n, light);
    color = distinct_from_background(color * factor);
#endif
    color = usable && alpha > 0.0 ? color : vec3(0.0);
    out_color = vec4(color * alpha, alpha);
#ifdef DEBUG_OUTPUTS
    out_debug = vec4(0.0);
#endif
}

#version 450
// The edge pass of antialiasing by coverage (`--effects aa=coverage`; engine:
// render::edge_blend). Drawn after every glyph, in each ellipsoid's outline's own rectangle
// grown by 0.75 pixel (ellipsoid_quad.vert with AA_EDGE), blended over what is there
// and depth-tested without writing depth. A pixel the glyph covers only partly (the glyph
// pass left it: common/coverage.glsl) gets the glyph's colour at the covered part's centroid
// — the ray through that point intersected exactly, shaded as the glyph pass shades, with its
// effects — at alpha = the pixel's exact coverage by the glyph. What lies behind is what the
// glyph pass drew there (the background, or another glyph's inside), so the edge blends over
// the background and over other glyphs alike, without sorting. Not exact where two glyphs'
// edges share a pixel (they blend in draw order), nor where glyphs cut each other (that
// crossing keeps the depth test's hard step); the exact method is `aa` (render::antialias).
#include "common/frame.glsl"
#include "common/shading.glsl"
#include "common/box_ray.glsl"
#include "common/coverage.glsl"

// Tested early at the quad's depth, the glyph's nearest (ellipsoid_quad.vert with AA_EDGE),
// then exactly against the depth drawn (render::edge_blend's copy). Writes no depth.
layout(early_fragment_tests) in;

layout(location = 0) out vec4 out_color;

void main() {
    PixelSilhouette s = pixel_silhouette();
    vec2 cover = pixel_coverage(s);
    if (v_whole == 1u || pixel_inside(s, 1e-3) || !(cover.x > 0.0)) discard;
    // The ray through the covered part's centroid (v_pixel_dx, v_pixel_dy: how the ray's point
    // on the centre's view plane moves per pixel; perspective turns the direction with it),
    // and its entry into the unit sphere; a ray that passes just outside (the slab is the
    // outline to first order) takes its point of closest approach, on the silhouette.
    BoxRay ray;
    fragment_ray(ray);
    vec3 f = v_forward_local;
    vec3 dir = ray.dir / max(ray.cos_view, 1e-6);  // unit forward component
    vec2 offset = cover.y * s.normal;
    vec3 shift = offset.x * v_pixel_dx + offset.y * v_pixel_dy;
    float z0 = -dot(v_eye_local, f);                // the centre's view depth
    vec3 point = v_local - dot(v_local, f) * dir + shift;
    if (ORTHOGRAPHIC == 0u) dir += shift / z0;
    vec3 inv_r = 1.0 / v_radii;
    vec3 o = point * inv_r, d = dir * inv_r;
    float a = dot(d, d);
    float s_closest = -dot(o, d) / a;
    vec3 foot = o + s_closest * d;
    float h2 = max(1.0 - dot(foot, foot), 0.0);
    vec3 u = o + (s_closest - sqrt(h2 / a)) * d;  // unit-sphere frame
    u /= max(length(u), 1.0);
    vec3 n = normalize(u * inv_r);
    vec3 color = shade(v_color, n, -normalize(dir));
#ifdef EFFECT_MAPS
    color = apply_effects(color, v_glyph, u, n);
#endif
    out_color = vec4(color, clamp(cover.x, 0.0, 1.0));
#ifdef DEBUG_OUTPUTS
    out_debug = vec4(0.0);  // alpha 0: the debug attachment keeps what lies behind
#endif
    // The centroid point's depth (its view depth the centre's plus its own along f), tested
    // as the glyph pass's fragments are (reversed-Z: nearer is greater).
    float view_depth = z0 + dot(u * v_radii, f);
    float depth = ORTHOGRAPHIC == 1u ? ortho_depth(view_depth)
                                     : frame.eye_near.w / max(view_depth, 1e-30);
    uvec2 px = uvec2(gl_FragCoord.xy);
    if (!(depth > frame.edge_depth.px[px.y * effect_target_width() + px.x])) discard;
}

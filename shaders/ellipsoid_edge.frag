#version 450
// The edge pass of antialiasing by coverage (`--effects aa=coverage`; engine:
// render::edge_blend) for glyphs drawn in box proxies (in quads the glyph pass blends its own
// edge pixels: AA_ONE_PASS). Drawn after every glyph, in a rectangle of each ellipsoid's outline
// (common/screen_ellipse.glsl: screen-aligned or the outline's own) grown by ½–√2/2 pixel
// (ellipsoid_quad.vert with AA_EDGE), blended (premultiplied) over what is there
// and depth-tested without writing depth. A pixel the glyph covers only partly (the glyph
// pass left it: common/coverage.glsl) gets the glyph's colour at the covered part's centroid
// — the ray through that point intersected exactly, shaded as the glyph pass shades, with its
// effects — at alpha = the pixel's coverage by the glyph. What lies behind is what the
// glyph pass drew there (the background, or another glyph's inside), so the edge blends over
// the background and over other glyphs alike, without sorting. Not exact where two glyphs'
// edges share a pixel (they blend in draw order); where glyphs cut each other the crossing
// pass blends after it (render::crossings); the exact method is `aa` (render::antialias).
#include "common/frame.glsl"
#include "common/shading.glsl"
#include "common/box_ray.glsl"
#include "common/coverage.glsl"

// Tested early at the quad's depth, the glyph's nearest (ellipsoid_quad.vert with AA_EDGE),
// then exactly against the depth drawn (render::edge_blend's copy). Writes no depth.
layout(early_fragment_tests) in;

layout(location = 0) out vec4 out_color;

// The edge pixel's colour (xyz) and depth (w): the glyph shaded once at the covered part's
// centroid — the ray through that point (its point on the plane through the centre normal
// to the view moved by v_pixel_dx, v_pixel_dy per pixel; perspective turns the direction
// with it) intersected exactly (the slab is the outline to first order: a ray that passes
// just outside takes its point of closest approach, on the silhouette), shaded as the glyph
// pass shades, with its effects. (The one-pass glyph shaders do the same inline, sharing
// their own intersection.)
vec4 edge_shade(PixelSilhouette s, vec2 cover) {
    BoxRay ray;
    fragment_ray(ray);
    vec3 f = v_forward_local;
    vec3 dir = ray.dir / max(ray.cos_view, 1e-6);  // unit forward component
    vec2 offset = cover.y * s.normal;
    vec3 shift = offset.x * v_pixel_dx + offset.y * v_pixel_dy;
    vec3 point = v_local - dot(v_local, f) * dir + shift;
    if (ORTHOGRAPHIC == 0u) dir -= shift / dot(v_eye_local, f);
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
    return vec4(color, local_point_depth(u * v_radii));
}

void main() {
    PixelSilhouette s = pixel_silhouette();
    vec2 cover = pixel_coverage(s);
    if (v_whole == 1u || pixel_inside(s, 1e-3) || !(cover.x > 0.0)) discard;
    vec4 edge = edge_shade(s, cover);
    float alpha = clamp(cover.x, 0.0, 1.0);
    out_color = vec4(edge.rgb * alpha, alpha);  // premultiplied (vk::pipeline's blending)
#ifdef DEBUG_OUTPUTS
    out_debug = vec4(0.0);  // alpha 0: the debug attachment keeps what lies behind
#endif
    // Tested as the glyph pass's fragments are (reversed-Z: nearer is greater).
    float depth = edge.w;
    uvec2 px = uvec2(gl_FragCoord.xy);
    if (!(depth > frame.edge_depth.px[px.y * effect_target_width() + px.x])) discard;
}

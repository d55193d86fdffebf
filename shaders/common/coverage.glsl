// Antialiasing by coverage (`--effects aa=coverage`; engine: render::edge_blend, README
// "Antialiasing"), fragment stage. Each pixel of an ellipsoid's footprint is either *inside*
// (the pixel square lies wholly within the exact silhouette: drawn opaque, as without
// antialiasing) or an *edge* pixel (partly covered: the glyph shaded once at the covered
// part's centroid, blended over what lies behind by its coverage). In screen-space quads the
// glyph pass draws both (AA_ONE_PASS: its quad reaches the pixels just outside the outline);
// in boxes, whose faces do not, the glyph pass draws the inside pixels and an edge pass the
// others, both classifying with the same function of the same per-glyph outline, so every
// pixel is drawn by one of them.
//
// The silhouette near a pixel: the vertex shader gives the glyph's exact outline on screen
// as an ellipse (common/screen_ellipse.glsl: Σ⁻¹ and the pixel's position from its centre,
// interpolated without perspective, so exact at every pixel). Its norm ρ = |δ|_Σ⁻¹ is 1 on
// the outline and linear along every line through the centre, so the signed distance of the
// pixel centre from the outline is (ρ − 1) / |∇ρ| pixels (exact for circles) and the glyph is
// locally the slab between the near outline and the far one 2/|∇ρ| pixels beyond (a chord
// through the centre: needles thinner than a pixel are covered by their width, not by a
// half-plane). The pixel square's coverage by that slab and the covered part's centroid along
// the normal follow in closed form (the square's projection onto the normal has a
// trapezoidal density). The outline is curved, the slab's sides straight: the near side is
// the outline's tangent at the centre's radial projection δ/ρ, and the outline falls behind
// it by κt²/2 at distance t along it (κ its curvature there), so across a chord of the
// pixel of length L whose middle lies s from the tangent point the slab over-covers by
// κ(L³/24 + s²L/2) (README, "Antialiasing by coverage": small glyphs' outlines curve a lot
// within a pixel). That is the near side moved inward by κ(L²/24 + s²/2), L taken as the
// square's longest chord across the normal: one shift, no second coverage. (Taking the area
// off chord by chord, both sides, measured the same error to 0.02/255 and 1e7 more
// instructions per frame on the 10,000-glyph grid.) The far side, which matters only for glyphs thinner than a pixel or
// two, stays straight. A few dozen operations per fragment, and no derivatives.

layout(location = 13) noperspective in vec2 v_rel;
layout(location = 14) flat in vec3 v_conic;
layout(location = 15) flat in vec3 v_pixel_dx;
layout(location = 16) flat in vec3 v_pixel_dy;
layout(location = 17) flat in uint v_whole;  // 1: drawn whole by the glyph pass

struct PixelSilhouette {
    float dist;       // signed distance of the pixel centre from the outline, pixels (> 0 out)
    vec2 normal;      // the outline's outward unit normal (screen axes of v_rel)
    float width;      // the glyph's width along the normal through the pixel, pixels
    float curvature;  // the outline's curvature at the near side's tangent point, 1 / pixels
    float along;      // the pixel centre's offset from that point along the tangent, pixels
};

PixelSilhouette pixel_silhouette() {
    vec2 delta = v_rel;
    if (delta == vec2(0.0)) delta.x = 1e-6;  // the centre itself: any direction will do
    vec2 md = vec2(v_conic.x * delta.x + v_conic.y * delta.y,
                   v_conic.y * delta.x + v_conic.z * delta.y);  // ∇(ρ²) / 2
    // 1/ρ and 1/|∇ρ| from two reciprocal square roots (the curvature needs both).
    float rho2 = dot(delta, md);
    float inv_rho = inversesqrt(max(rho2, 1e-30));
    float rho = rho2 * inv_rho;
    float inv_len = inversesqrt(max(dot(md, md), 1e-30));
    float inv_grad = rho * inv_len;  // 1 / |∇ρ|
    PixelSilhouette p;
    p.normal = md * inv_len;
    p.dist = (rho - 1.0) * inv_grad;
    p.width = 2.0 * inv_grad;
    // The level set through the pixel is the outline scaled by ρ about the centre, so the
    // outline's curvature at δ/ρ is ρ times the level set's at δ, which for ρ² = δᵀ C δ comes
    // to det C / |∇ρ|³ (each factor of C scaled by 1/|∇ρ| first: no overflow for tiny glyphs).
    vec3 c = v_conic * inv_grad;
    p.curvature = (c.x * c.z - c.y * c.y) * inv_grad;
    // The near side touches the outline at δ/ρ.
    p.along = (1.0 - inv_rho) * dot(delta, vec2(-p.normal.y, p.normal.x));
    return p;
}

// The pixel's coverage by the glyph (the slab u ∈ [−dist − width, −dist] along the normal)
// in x, and in y the centroid of the covered part along the normal, pixels from the centre.
// The square's projection u onto a unit normal with absolute components (a, b), a ≥ b, has a
// trapezoidal distribution; without branches (a CPU rasterizer runs every branch of a shader
// for every pixel, taken or not): u = a X + b Y with X, Y uniform on [−½, ½] has the
// density Σ ± max(u + k, 0) / (a b) over k = h, e, −e, −h (signs +, −, −, +), so its CDF and
// first moment below t are sums of the same four clamped polynomials, x²/2 and x²(x/3 − k/2)
// with x = max(t + k, 0). b is kept above 1e-3 (a normal along a pixel axis: the square's
// density is then a box blurred by a thousandth of a pixel). The near side is first moved
// inward by the curvature's share (above), by at most half the glyph's width there.
vec2 pixel_coverage(PixelSilhouette s) {
    float a = max(abs(s.normal.x), abs(s.normal.y));
    float b = max(min(abs(s.normal.x), abs(s.normal.y)), 1e-3);
    float h = 0.5 * (a + b), e = 0.5 * (a - b);
    vec4 k = vec4(h, e, -e, -h);
    const vec4 signs = vec4(1.0, -1.0, -1.0, 1.0);
    float shift = min(s.curvature * ((1.0 / 24.0) / (a * a) + 0.5 * s.along * s.along),
                      0.5 * s.width);
    float hi = clamp(-s.dist - shift, -h, h), lo = clamp(-s.dist - s.width, -h, h);
    vec4 x_hi = max(vec4(hi) + k, 0.0), x_lo = max(vec4(lo) + k, 0.0);
    vec4 q_hi = x_hi * x_hi, q_lo = x_lo * x_lo;
    float area = 0.5 * dot(signs, q_hi - q_lo);  // the covered fraction times a b
    float moment = dot(signs, q_hi * (x_hi * (1.0 / 3.0) - 0.5 * k)
                              - q_lo * (x_lo * (1.0 / 3.0) - 0.5 * k));
    return vec2(area / (a * b), moment / max(area, 1e-9));
}

// Whether the glyph covers the whole pixel square: the pixel is drawn by the glyph pass.
// `slack` widens the test (the edge pass uses a little, so that no pixel both passes leave
// for rounding is left undrawn).
bool pixel_inside(PixelSilhouette s, float slack) {
    float h = 0.5 * (abs(s.normal.x) + abs(s.normal.y));
    return s.dist <= -h - slack && s.dist + s.width >= h + slack;
}

// Reversed-Z depth of view depth z.
float view_depth_depth(float z) {
    return ORTHOGRAPHIC == 1u ? ortho_depth(z) : frame.eye_near.w / max(z, 1e-30);
}

// The depth of the glyph-frame point p (reversed-Z; from its view depth).
float local_point_depth(vec3 p) {
    return view_depth_depth(dot(p - v_eye_local, v_forward_local));
}

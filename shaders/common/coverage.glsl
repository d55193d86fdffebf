// Antialiasing by coverage (`--effects aa=coverage`; engine: render::edge_blend, README
// "Antialiasing"), fragment stage. Each pixel of an ellipsoid's footprint is either *inside* (the pixel square
// lies wholly within the exact silhouette: the glyph pass draws it, opaque, as without
// antialiasing) or an *edge* pixel (partly covered: the glyph pass leaves it, so it shows
// what lies behind, and the edge pass blends the glyph over that by its coverage, shaded once
// at the covered part's centroid). Both passes classify with the same function of the same
// per-glyph outline, so every pixel is drawn by one of them.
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
// trapezoidal density). A few dozen operations per fragment, and no derivatives.

layout(location = 13) noperspective in vec2 v_rel;
layout(location = 14) flat in vec3 v_conic;
layout(location = 15) flat in vec3 v_pixel_dx;
layout(location = 16) flat in vec3 v_pixel_dy;
layout(location = 17) flat in uint v_whole;  // 1: drawn whole by the glyph pass

struct PixelSilhouette {
    float dist;     // signed distance of the pixel centre from the outline, pixels (> 0 out)
    vec2 normal;    // the outline's outward unit normal (screen axes of v_rel)
    float width;    // the glyph's width along the normal through the pixel, pixels
};

PixelSilhouette pixel_silhouette() {
    vec2 delta = v_rel;
    if (delta == vec2(0.0)) delta.x = 1e-6;  // the centre itself: any direction will do
    vec2 md = vec2(v_conic.x * delta.x + v_conic.y * delta.y,
                   v_conic.y * delta.x + v_conic.z * delta.y);  // ∇(ρ²) / 2
    float rho = sqrt(max(dot(delta, md), 0.0));
    float len = length(md);
    float grad = len / max(rho, 1e-30);  // |∇ρ|
    PixelSilhouette p;
    p.normal = md / max(len, 1e-30);
    p.dist = (rho - 1.0) / grad;
    p.width = 2.0 / grad;
    return p;
}

// Fraction of the unit pixel square whose projection u on a unit normal with absolute
// components (a, b), a ≥ b, is at most t: the trapezoidal distribution of u.
float square_cdf(float t, float a, float b) {
    float h = 0.5 * (a + b), e = 0.5 * (a - b);
    if (t <= -h) return 0.0;
    if (t >= h) return 1.0;
    if (t < -e) {
        float k = t + h;
        return k * k / (2.0 * a * b);
    }
    if (t <= e) return 0.5 + t / a;
    float k = h - t;
    return 1.0 - k * k / (2.0 * a * b);
}

// ∫ u dF(u) over u ≤ t for the same distribution (its first moment below t).
float square_moment(float t, float a, float b) {
    float h = 0.5 * (a + b), e = 0.5 * (a - b);
    if (t <= -h || t >= h) return 0.0;
    if (t < -e) {
        float k = t + h;
        return k * k * (k / 3.0 - 0.5 * h) / (a * b);
    }
    if (t <= e) return (t * t - e * e) / (2.0 * a) + b * (b / 3.0 - 0.5 * h) / a;
    float k = h - t;
    return -k * k * (0.5 * h - k / 3.0) / (a * b);
}

// The pixel's coverage by the glyph (the slab u ∈ [−dist − width, −dist] along the normal)
// in x, and in y the centroid of the covered part along the normal, pixels from the centre.
vec2 pixel_coverage(PixelSilhouette s) {
    float a = max(abs(s.normal.x), abs(s.normal.y));
    float b = min(abs(s.normal.x), abs(s.normal.y));
    float hi = -s.dist, lo = -s.dist - s.width;
    float covered = square_cdf(hi, a, b) - square_cdf(lo, a, b);
    float moment = square_moment(hi, a, b) - square_moment(lo, a, b);
    return vec2(covered, covered > 0.0 ? moment / covered : 0.0);
}

// Whether the glyph covers the whole pixel square: the pixel is drawn by the glyph pass.
// `slack` widens the test (the edge pass uses a little, so that no pixel both passes leave
// for rounding is left undrawn).
bool pixel_inside(PixelSilhouette s, float slack) {
    float h = 0.5 * (abs(s.normal.x) + abs(s.normal.y));
    return s.dist <= -h - slack && s.dist + s.width >= h + slack;
}

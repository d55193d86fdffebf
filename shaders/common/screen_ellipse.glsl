// The exact silhouette of an ellipsoid on screen, once per glyph in the vertex shader, for
// antialiasing by coverage (common/coverage.glsl reads it per fragment). Vertex stage only.
//
// Screen coordinates here are pixels from the screen's centre along NDC x and y (so a unit is
// one pixel in each axis whichever way the framebuffer's y runs). Under the projection P
// (3×4, homogeneous) the outline of the ellipsoid {c + M s : |s| = 1} (M = R Λ) is the conic
// whose dual is P Q* Pᵀ = K Kᵀ − e eᵀ, with K = P₃ M (the first three columns of P times M)
// and e = P (c, 1): the dual of the ellipse {x : (x − m)ᵀ Σ⁻¹ (x − m) = 1} is, scaled to −1 in
// its corner, [[Σ − m mᵀ, −m], [−mᵀ, −1]]. Everything is taken relative to the centre's own
// projection p0 (e' = (0, 0, e_z) exactly), which keeps small glyphs far from the screen's
// centre free of cancellation. Exact for both projections (orthographic: K's last row is 0).
// The projection is assumed symmetric (no off-axis shift): rows 0 and 1 of view_proj are then
// the camera's right and up, scaled.

layout(location = 13) noperspective out vec2 v_rel;   // the pixel minus the outline's centre
layout(location = 14) flat out vec3 v_conic;         // Σ⁻¹ as (xx, xy, yy), pixels⁻²
layout(location = 15) flat out vec3 v_pixel_dx;      // per pixel along x: the ray's point on
layout(location = 16) flat out vec3 v_pixel_dy;      // the centre's view plane, glyph frame
layout(location = 17) flat out uint v_whole;         // 1: drawn whole by the glyph pass

struct ScreenEllipse {
    vec2 centre;     // the outline's centre, screen pixels from the screen's centre
    vec3 sigma;      // Σ as (xx, xy, yy), pixels²: the outline is {x : |x − centre|_Σ⁻¹ = 1}
    vec3 conic;      // Σ⁻¹ as (xx, xy, yy)
    vec3 pixel_dx;   // per pixel along x and y: the ray's point on the centre's view plane,
    vec3 pixel_dy;   // glyph frame
    vec3 right, up;  // the camera's right and up (scene frame): screen x and y
    float ppu;       // pixels per scene unit at unit view depth (orthographic: at any)
    vec2 scale;      // pixels per NDC unit along x and y (half the screen's size)
    float z0;        // the centre's view depth
    bool whole;      // drawn whole by the glyph pass (see screen_ellipse)
};

// The outline of the glyph at `center` (scene coordinates) with rotation R and radii. A glyph
// the near plane reaches (or whose box it cuts, which the box proxy draws inside out), or
// without an outline, is drawn whole by the glyph pass, unantialiased, and not by the edge
// pass: the same decision from the same data in both passes' vertex shaders.
ScreenEllipse screen_ellipse(vec3 center, mat3 R, vec3 radii) {
    mat4 vp = frame.view_proj;
    vec4 row0 = vec4(vp[0][0], vp[1][0], vp[2][0], vp[3][0]);
    vec4 row1 = vec4(vp[0][1], vp[1][1], vp[2][1], vp[3][1]);
    vec4 row3 = vec4(vp[0][3], vp[1][3], vp[2][3], vp[3][3]);
    ScreenEllipse el;
    el.ppu = max(frame.pixels_per_unit, 1e-30);
    el.scale = el.ppu / vec2(length(row0.xyz), length(row1.xyz));
    vec2 scale = el.scale;
    mat3 Rt = transpose(R);
    // Rows of K = P₃ R Λ, and e = P (c, 1).
    vec3 k0 = scale.x * radii * (Rt * row0.xyz);
    vec3 k1 = scale.y * radii * (Rt * row1.xyz);
    vec3 k2 = radii * (Rt * row3.xyz);
    vec4 ch = vec4(center, 1.0);
    vec3 e = vec3(scale.x * dot(row0, ch), scale.y * dot(row1, ch), dot(row3, ch));
    vec2 p0 = e.xy / e.z;
    vec3 q0 = k0 - p0.x * k2, q1 = k1 - p0.y * k2;
    float lambda = (e.z - length(k2)) * (e.z + length(k2));
    vec2 m = -vec2(dot(q0, k2), dot(q1, k2)) / lambda;
    el.sigma = vec3(dot(q0, q0), dot(q0, q1), dot(q1, q1)) / lambda
             + vec3(m.x * m.x, m.x * m.y, m.y * m.y);
    float det = el.sigma.x * el.sigma.z - el.sigma.y * el.sigma.y;
    el.conic = vec3(el.sigma.z, -el.sigma.y, el.sigma.x) / det;
    el.centre = p0 + m;
    // The ray's point on the plane through the centre normal to the view, per pixel: the
    // camera's right and up over pixels per unit, at the centre's view depth (perspective).
    el.right = normalize(row0.xyz);
    el.up = normalize(row1.xyz);
    el.z0 = ORTHOGRAPHIC == 1u ? -dot(frame.eye_near.xyz - center, frame.forward.xyz) : e.z;
    float at = ORTHOGRAPHIC == 1u ? 1.0 : e.z;
    el.pixel_dx = Rt * el.right * (at / el.ppu);
    el.pixel_dy = Rt * el.up * (at / el.ppu);
    vec3 eye_local = Rt * (frame.eye_near.xyz - center);
    vec3 forward_local = Rt * frame.forward.xyz;
    float c_f = -dot(eye_local, forward_local);
    el.whole = !(lambda > 0.0 && det > 0.0)
            || c_f - length(radii * forward_local) <= frame.eye_near.w * 1.001
            || box_cut_by_near_plane(eye_local, radii * BOX_MARGIN, forward_local);
    return el;
}

// The rectangle the glyph is drawn in, in screen pixels: the outline's own (along its
// principal axes u and the perpendicular; a thin glyph at 45° costs its area, not its
// bounding square's) where its area is at most ROTATED_RECT_SHARE of the screen-aligned
// one's, else the screen-aligned one (lavapipe draws a rectangle along the pixel axes for
// less, area for area, than a rotated one: on the 10,000-glyph grid, analytic, 3.16e8
// instructions per frame with the outline's own always, 3.03e8 with the screen-aligned
// always, 3.00e8 so; the image the same to 1/255 at all but a few pixels). Either is grown by the pixel square's half-extent
// along its axis u, ½(|u_x| + |u_y|) (the same along the perpendicular), and by `pad` pixels
// more: a pixel whose square meets the outline has its centre within that of the outline's
// extreme along either axis, so it lies in the rectangle (½ px along the pixel axes, √2/2
// at 45°). `fits`: it is at most twice the screen's size; a larger one keeps the
// screen-aligned rectangle of the glyph's bounds instead (clamped to the screen), so that no
// vertex lies so far off screen that the interpolated v_rel loses a pixel's precision.
const float ROTATED_RECT_SHARE = 0.75;  // 0.65-1 measured alike, within 0.3 %

struct OutlineRect {
    vec2 u;       // the outline's first principal axis (the second is its perpendicular)
    vec2 extent;  // half sizes along the two axes, pixels
    bool fits;
};

OutlineRect outline_rect(ScreenEllipse el, float pad) {
    // Σ's principal axes in closed form, without trigonometry (a CPU rasterizer evaluates
    // this per vertex): the larger eigenvalue λ₁ = (a + c)/2 + r, r = √(((a − c)/2)² + b²),
    // its eigenvector (h + r, b) where h = (a − c)/2 ≥ 0, else (b, r − h) (the one without
    // cancellation), and the half sizes along the axes √λ₁ and √λ₂, λ₂ = det Σ / λ₁.
    float h = 0.5 * (el.sigma.x - el.sigma.z), b = el.sigma.y;
    float r_disc = sqrt(h * h + b * b);
    float lambda1 = 0.5 * (el.sigma.x + el.sigma.z) + r_disc;
    float lambda2 = (el.sigma.x * el.sigma.z - b * b) / max(lambda1, 1e-30);
    vec2 axis = h >= 0.0 ? vec2(h + r_disc, b) : vec2(b, r_disc - h);
    float axis_len = length(axis);
    OutlineRect r;
    r.u = axis_len > 0.0 ? axis / axis_len : vec2(1.0, 0.0);
    float half_u = sqrt(max(lambda1, 0.0));
    float half_v = sqrt(max(lambda2, 0.0));
    r.extent = max(vec2(half_u, half_v) + (0.5 * (abs(r.u.x) + abs(r.u.y)) + pad), 0.0);
    // The screen-aligned one: half sizes √Σxx and √Σyy, grown by ½ pixel.
    vec2 aligned = sqrt(max(el.sigma.xz, 0.0)) + (0.5 + pad);
    if (!(r.extent.x * r.extent.y < ROTATED_RECT_SHARE * aligned.x * aligned.y)) {
        r.u = vec2(1.0, 0.0);
        r.extent = aligned;
    }
    r.fits = max(r.extent.x, r.extent.y) <= 2.0 * max(el.scale.x, el.scale.y);
    return r;
}

// Corner `vertex` of the rectangle (bit 0: along u, bit 1: along its perpendicular), NDC.
vec2 outline_corner(ScreenEllipse el, OutlineRect r, int vertex) {
    vec2 v = vec2(-r.u.y, r.u.x);
    vec2 corner = el.centre + ((vertex & 1) == 0 ? -r.extent.x : r.extent.x) * r.u
                            + ((vertex & 2) == 0 ? -r.extent.y : r.extent.y) * v;
    return corner / el.scale;
}

// The outputs above for a vertex at clip position `clip`.
void set_coverage_outputs(ScreenEllipse el, vec4 clip) {
    v_rel = clip.xy / clip.w * el.scale - el.centre;
    v_conic = el.conic;
    v_pixel_dx = el.pixel_dx;
    v_pixel_dy = el.pixel_dy;
    v_whole = el.whole ? 1u : 0u;
}

#version 450
// Tight screen-space proxy of one ellipsoid: the screen-aligned rectangle that bounds its exact
// perspective silhouette (Sigg et al. 2006), 4 corners (6 indices). It feeds the same fragment
// shaders as the box proxy (box_ray.glsl with QUAD_PROXY): every pixel centre the silhouette
// covers is inside the rectangle, and the fragment shader finds the ray's entry into the box
// itself, so what is drawn is exactly what the box proxy draws, on about half the stamps.
//
// The bounds. In view coordinates (eye at 0; rows u, v of the view-projection give NDC x = u·p/
// f·p, y = v·p/f·p), the plane through the eye with normal u − x·f touches the ellipsoid
// {c + M s : |s| = 1} (M = R Λ) where ((u − x f)·c)² = |Mᵀ(u − x f)|². With c_u = u·c, m_u = Mᵀu
// (and so on) that is A x² − 2 B x + C = 0 with A = c_f² − |m_f|², B = c_u c_f − m_u·m_f,
// C = c_u² − |m_u|², and the discriminant B² − A C expands into two sums of squares,
//   |m_u × m_f|² + |c_f m_u − c_u m_f|²,
// free of the cancellation that B² − A C has in f32 for small or thin glyphs far away.
//
// Glyphs that reach the near plane (the eye inside or beside them) have no such bound: they get
// the rectangle of their box clipped to the near plane (its corners in front and its edges'
// crossings), which is the whole screen with the eye inside the box. So do superquadrics
// (QUAD_BOUNDS_BOX), which are not inside the ellipsoid of their radii.
//
// Orthographic (ORTHOGRAPHIC): NDC is affine in the point, so the ellipsoid's rectangle is its
// centre's NDC ± |Mᵀu| (the support of {M s : |s| = 1} along u), and the box's is its centre ±
// Σ h_i |(Rᵀu)_i|, whatever the near plane cuts (the fragment stage starts the rays there).
#include "common/config.glsl"
#include "common/glyph.glsl"
#include "common/frame.glsl"
#if defined(LISTED_INSTANCES) || defined(PULLED_RECORDS)
// The raster half of the `splat` hybrid: instance i is glyph list[i] of the records buffer,
// as the splat pass listed it (as in ellipsoid_box.vert). Pulled records: vertex v is corner
// v mod 4 of glyph v / 4 (many quads per draw: a CPU driver runs the vertex shader and its
// draw set-up per instance, 4 corners in 8 lanes).
vec3 in_center;
float in_radius;
uvec2 in_ratios;
uvec2 in_rotation;
vec4 in_color;
#else
layout(location = 0) in vec3 in_center;
layout(location = 1) in float in_radius;
layout(location = 2) in uvec2 in_ratios;
layout(location = 3) in uvec2 in_rotation;
layout(location = 4) in vec4 in_color;
#endif
#ifdef AA_CROSSINGS
// Antialiasing by coverage's crossings (engine: render::crossings): one instance per pair of
// glyphs that cut each other, the record indices of the glyph drawn (x) and of the other (y);
// the records pulled by address.
layout(location = 5) in uvec2 in_pair;
// A box bounding the curve where their surfaces meet (world axes, scene origin): its centre
// and half size.
layout(location = 6) in vec3 in_crossing_center;
layout(location = 7) in vec3 in_crossing_half;
// The other glyph in this one's frame (rotated and centred on it): its centre, radii, colour,
// the rotation from its frame into this one's, and its record index (its effect map).
layout(location = 18) flat out vec3 v_partner_center;
layout(location = 19) flat out vec3 v_partner_radii;
layout(location = 20) flat out vec3 v_partner_color;
layout(location = 21) flat out mat3 v_partner_to_local;
layout(location = 24) flat out uint v_partner_glyph;
#endif
#ifdef LISTED_ORIGINS
// Occlusion culling's draw list holds copies of the records: each one's own index beside it
// (engine: render::occlusion, `origins`), for its effect map and its antialiasing id.
layout(location = 5) in uint in_record;
#endif

#ifdef AA_COVERAGE
#include "common/screen_ellipse.glsl"
#endif
layout(location = 0) out vec3 v_local;     // the pixel's ray meets the quad's plane here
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
#endif
#ifdef DEBUG_OUTPUTS
layout(location = 6) flat out mat3 v_to_world;
#endif

#if defined(AA_EDGE) || defined(AA_ONE_PASS)
// Antialiasing by coverage's edge pass (AA_EDGE), or the glyph pass that blends its own edge
// pixels (AA_ONE_PASS), also draws the pixels just outside the silhouette that it covers
// partly: its screen-aligned rectangle (for glyphs larger than the screen, below) is a pixel
// larger all round.
const float EDGE_PAD_PX = 1.1;
// It draws every pixel whose square the outline crosses: the outline's rectangle grown by
// the pixel square's half-extent along its axes (common/screen_ellipse.glsl) and a little
// more, for rounding.
const float OUTLINE_PAD_PX = 0.01;
#else
const float EDGE_PAD_PX = 0.1;
#endif

// Rectangle (x0, y0, x1, y1) in NDC bounding the box {c + R (h ∘ s) : |s|∞ ≤ 1} clipped to
// view depth ≥ near. The clipped box's projection has its extremes at its vertices: the
// corners in front of the near plane, and where its edges cross that plane, which lie within
// the box's own extent along each of the view rows at depth near. Bounding those crossings by
// that extent (instead of finding the 12 edges' crossings) is conservative and costs a
// fraction: a CPU rasterizer runs this for every vertex of every glyph whether or not its
// glyph reaches the near plane (the branch is not skipped), 1.8e7 instructions of the 10,000
// grid's 2.1e8 per frame with the crossings found exactly. The bound is looser only where
// the plane grazes a corner; a section wider than the near distance covers the screen anyway.
vec4 clipped_box_rect(vec3 c, mat3 Rt, vec3 half_size, vec3 row0, vec3 row1, vec3 f,
                      float near) {
    // The centre and the three half axes in view coordinates (u·p, v·p, f·p).
    vec3 centre = vec3(dot(row0, c), dot(row1, c), dot(f, c));
    vec3 ru = half_size * (Rt * row0), rv = half_size * (Rt * row1), rf = half_size * (Rt * f);
    vec3 ax0 = vec3(ru.x, rv.x, rf.x), ax1 = vec3(ru.y, rv.y, rf.y), ax2 = vec3(ru.z, rv.z, rf.z);
    vec4 rect = vec4(1e30, 1e30, -1e30, -1e30);
    bool behind = false;
    for (int i = 0; i < 8; ++i) {
        vec3 a = centre + ((i & 1) == 0 ? -ax0 : ax0) + ((i & 2) == 0 ? -ax1 : ax1)
                        + ((i & 4) == 0 ? -ax2 : ax2);
        if (a.z >= near) {
            vec2 ndc = a.xy / a.z;
            rect = vec4(min(rect.xy, ndc), max(rect.zw, ndc));
        } else {
            behind = true;
        }
    }
    if (behind) {
        vec2 reach = abs(ax0.xy) + abs(ax1.xy) + abs(ax2.xy);
        rect = vec4(min(rect.xy, (centre.xy - reach) / near),
                    max(rect.zw, (centre.xy + reach) / near));
    }
    return rect;
}

void main() {
#ifdef LISTED_INSTANCES
    InstanceRecord record = frame.splat_instances.g[frame.splat_raster.list[gl_InstanceIndex]];
#elif defined(AA_CROSSINGS)
    uint glyph_index = in_pair.x;
    InstanceRecord record = frame.glyph_records.g[glyph_index];
#elif defined(PULLED_RECORDS)
    uint glyph_index = uint(gl_VertexIndex) >> 2;
    InstanceRecord record = frame.glyph_records.g[glyph_index];
#endif
#if defined(LISTED_INSTANCES) || defined(PULLED_RECORDS)
    in_center = record.center;
    in_radius = record.radius;
    in_ratios = uvec2(record.ratios & 0xFFFFu, record.ratios >> 16);
    in_rotation = uvec2(record.rot_lo, record.rot_hi);
    in_color = unpackUnorm4x8(record.color);
#endif
#ifdef AA_CROSSINGS
    // The other glyph of the pair, read and unpacked once for its outline and its outputs.
    InstanceRecord partner = frame.glyph_records.g[in_pair.y];
    mat3 partner_R = rotation_matrix(unpack_rotation(uvec2(partner.rot_lo, partner.rot_hi)));
    vec3 partner_radii =
        unpack_radii(partner.radius, uvec2(partner.ratios & 0xFFFFu, partner.ratios >> 16));
#endif
    mat3 R = rotation_matrix(unpack_rotation(in_rotation));
    vec3 radii = unpack_radii(in_radius, in_ratios);
    vec3 half_size = radii * BOX_MARGIN;
    mat3 Rt = transpose(R);
    vec3 eye = frame.eye_near.xyz;
    float near = frame.eye_near.w;
    vec3 eye_local = Rt * (eye - in_center);
    vec3 f = frame.forward.xyz;
    mat4 vp = frame.view_proj;
    vec3 row0 = vec3(vp[0][0], vp[1][0], vp[2][0]);
    vec3 row1 = vec3(vp[0][1], vp[1][1], vp[2][1]);

    vec3 c = in_center - eye;
    float c_f = dot(f, c);
    vec3 m_f = radii * (Rt * f);  // Mᵀf = Λ Rᵀ f
    float extent_f = length(m_f);  // half depth extent of the ellipsoid along f
    vec4 rect;
#ifdef AA_CROSSINGS
    // The view depth of the crossing box's nearest corner (the near plane where the box
    // reaches it): the crossing pass's quad lies there, tested early (ellipsoid_crossing.frag).
    float crossing_near = 1.001 * near;
#endif
#ifdef AA_COVERAGE
    ScreenEllipse outline = screen_ellipse(in_center, R, radii);
#endif
#ifdef QUAD_BOUNDS_BOX
    // Superquadrics fill their box beyond the ellipsoid of the same radii: bound the box.
    float reach_f = dot(half_size, abs(Rt * f));  // the box's half depth extent
    bool near_cut = c_f - reach_f <= near * 1.001;
    bool box_bounds = true;
#else
    float reach_f = extent_f * BOX_MARGIN;
    bool near_cut = c_f - extent_f <= near * 1.001;
    bool box_bounds = near_cut;
#endif
    if (ORTHOGRAPHIC == 1u) {
        vec2 mid = vec2(dot(row0, c), dot(row1, c));
#ifdef QUAD_BOUNDS_BOX
        vec2 half_ndc = vec2(dot(half_size, abs(Rt * row0)), dot(half_size, abs(Rt * row1)));
#else
        vec2 half_ndc = vec2(length(radii * (Rt * row0)), length(radii * (Rt * row1)));
#endif
        rect = vec4(mid - half_ndc, mid + half_ndc);
        vec2 pixel = vec2(length(row0), length(row1)) / max(frame.pixels_per_unit, 1e-30);
        vec2 pad = (rect.zw - rect.xy) * 1e-3 + EDGE_PAD_PX * pixel;
        rect += vec4(-pad, pad);
    } else if (box_bounds) {
        rect = clipped_box_rect(c, Rt, half_size, row0, row1, f, near);
    } else {
#if defined(AA_EDGE) || defined(AA_ONE_PASS)
        // The outline's screen-aligned rectangle is this bound (the silhouette's extremes
        // along x and y): taken from it, not computed twice per vertex.
        vec2 half_px = sqrt(max(outline.sigma.xz, 0.0));
        rect = vec4(outline.centre - half_px, outline.centre + half_px) / outline.scale.xyxy;
#else
        vec3 m_u = radii * (Rt * row0), m_v = radii * (Rt * row1);
        float c_u = dot(row0, c), c_v = dot(row1, c);
        float A = (c_f - extent_f) * (c_f + extent_f);
        vec3 wu = c_f * m_u - c_u * m_f, wv = c_f * m_v - c_v * m_f;
        vec3 xu = cross(m_u, m_f), xv = cross(m_v, m_f);
        float hu = sqrt(dot(xu, xu) + dot(wu, wu)), hv = sqrt(dot(xv, xv) + dot(wv, wv));
        float Bu = c_u * c_f - dot(m_u, m_f), Bv = c_v * c_f - dot(m_v, m_f);
        rect = vec4(Bu - hu, Bv - hv, Bu + hu, Bv + hv) / A;
#endif
        // A fraction of a pixel of slack for the fragment tests' own rounding (and the SDF's
        // hit tolerance, 1e-4 of the glyph's size) at the silhouette.
        // (one pixel is |row0| / a of NDC x and |row1| / a of y, a = pixels_per_unit).
        vec2 pixel = vec2(length(row0), length(row1)) / max(frame.pixels_per_unit, 1e-30);
        vec2 pad = (rect.zw - rect.xy) * 1e-3 + EDGE_PAD_PX * pixel;
        rect += vec4(-pad, pad);
    }
    // Off screen, or nothing in front of the near plane: a degenerate quad draws nothing.
    bool visible = rect.x <= 1.0 && rect.y <= 1.0 && rect.z >= -1.0 && rect.w >= -1.0
                   && rect.x <= rect.z && c_f + reach_f >= near;
    rect = clamp(rect, -1.0, 1.0);
    vec2 ndc = vec2((gl_VertexIndex & 1) == 0 ? rect.x : rect.z,
                    (gl_VertexIndex & 2) == 0 ? rect.y : rect.w);
#if defined(AA_EDGE) || defined(AA_ONE_PASS)
    // Antialiasing by coverage draws in a rectangle of the outline's (its own, along its
    // principal axes, or the screen-aligned one: common/screen_ellipse.glsl), grown to the
    // pixels whose squares the outline crosses. The quad stays in the same plane, so the glyph
    // pass's inside pixels keep their colours (the ray's entry into the box is found per
    // fragment).
#ifdef AA_CROSSINGS
    // The pixels the crossing reaches: within both outlines' screen-aligned rectangles and
    // the rectangle of the curve's box on screen (its corners projected), each grown by a
    // pixel; where the near plane reaches the box, the outlines' alone.
    ScreenEllipse other_outline = screen_ellipse(partner.center, partner_R, partner_radii);
    if (!outline.whole && !other_outline.whole) {
        vec2 pixel = 1.0 / outline.scale;  // NDC per pixel
        vec2 pad = (sqrt(max(outline.sigma.xz, 0.0)) + EDGE_PAD_PX) * pixel;
        vec2 other_pad = (sqrt(max(other_outline.sigma.xz, 0.0)) + EDGE_PAD_PX) * pixel;
        vec4 both = vec4(max(outline.centre * pixel - pad, other_outline.centre * pixel - other_pad),
                         min(outline.centre * pixel + pad, other_outline.centre * pixel + other_pad));
        vec4 curve = vec4(1e30, 1e30, -1e30, -1e30);
        bool behind = false;
        float nearest = 1e30;
        for (int i = 0; i < 8; ++i) {
            vec3 corner = in_crossing_center
                + vec3((i & 1) == 0 ? -1.0 : 1.0, (i & 2) == 0 ? -1.0 : 1.0,
                       (i & 4) == 0 ? -1.0 : 1.0) * in_crossing_half;
            vec4 clip = vp * vec4(corner, 1.0);
            float z = dot(corner - eye, f);
            behind = behind || z <= near * 1.001;
            nearest = min(nearest, z);
            vec2 p = clip.xy / clip.w;
            curve = vec4(min(curve.xy, p), max(curve.zw, p));
        }
        if (!behind) {
            curve += vec4(-EDGE_PAD_PX * pixel, EDGE_PAD_PX * pixel);
            both = vec4(max(both.xy, curve.xy), min(both.zw, curve.zw));
            crossing_near = nearest;
        }
        visible = visible && both.x <= both.z && both.y <= both.w;
        both = clamp(both, -1.0, 1.0);
        ndc = vec2((gl_VertexIndex & 1) == 0 ? both.x : both.z,
                   (gl_VertexIndex & 2) == 0 ? both.y : both.w);
    }
#else
    OutlineRect outline_box = outline_rect(outline, OUTLINE_PAD_PX);
    if (!outline.whole && outline_box.fits) {
        ndc = outline_corner(outline, outline_box, gl_VertexIndex);
    }
#endif
#endif

    // The quad lies in the plane at the glyph centre's view depth (at its far end when the near
    // plane cuts the glyph, always in front of the eye); its corner is where the corner's ray
    // meets it, so the interpolated v_local is where each pixel's ray meets that plane, near the
    // glyph. The fragment's ray direction is v_local − v_eye_local: the plane must not be much
    // nearer the eye than the glyph's size, or that difference loses the direction's precision.
    vec3 across = ndc.x * row0 / dot(row0, row0) + ndc.y * row1 / dot(row1, row1);
    float depth = near_cut ? max(2.0 * near, c_f + reach_f) : c_f;
#ifdef AA_EDGE
    // The edge pass (ellipsoid_edge.frag) tests its fragments early at this plane's depth:
    // the glyph's nearest, so that only fragments wholly behind what is drawn are dropped.
    depth = max(c_f - reach_f, 1.001 * near);
#endif
#ifdef AA_CROSSINGS
    depth = crossing_near;
#endif
    // Perspective: the corner's ray from the eye; orthographic: from its point on the eye's
    // plane, along f.
    vec3 ray = ORTHOGRAPHIC == 1u ? f : f + across;
    vec3 origin = ORTHOGRAPHIC == 1u ? eye + across : eye;
    v_local = ORTHOGRAPHIC == 1u ? eye_local + Rt * (across + depth * f)
                                 : eye_local + depth * (Rt * ray);
    v_eye_local = eye_local;
    v_radii = radii;
    v_color = in_color.rgb;
    v_forward_local = Rt * f;
    v_inside = near_cut ? 1u : 0u;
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
#ifdef AA_CROSSINGS
    v_partner_center = Rt * (partner.center - in_center);
    v_partner_radii = partner_radii;
    v_partner_color = unpackUnorm4x8(partner.color).rgb;
    v_partner_to_local = Rt * partner_R;
    v_partner_glyph = in_pair.y;
#endif
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(frame_effect_maps());
    v_light_local = vec4(transpose(R) * light.xyz, light.w);
#endif
#ifdef DEBUG_OUTPUTS
    v_to_world = R;
#endif
    gl_Position = visible ? frame.view_proj * vec4(origin + depth * ray, 1.0)
                          : vec4(2.0, 2.0, 0.5, 1.0);
#ifdef AA_COVERAGE
    set_coverage_outputs(outline, gl_Position);
#ifdef AA_EDGE
    if (outline.whole) gl_Position = vec4(2.0, 2.0, 0.5, 1.0);  // the glyph pass draws it all
#endif
#endif
}

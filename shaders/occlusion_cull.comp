#version 450
// Two-phase occlusion culling per glyph (Haar & Aaltonen 2015; niagara's scheme). PHASE 0,
// before any drawing: the glyphs that were visible in the last frame are listed (front of the
// draw list) for the early pass. PHASE 1, after the early pass and the depth pyramid built from
// its depth: every glyph is tested against the pyramid; the visible ones that the early pass did
// not draw are listed (back of the draw list) for the late pass, and each glyph's flag becomes
// this frame's verdict, for the next frame's early pass.
//
// The test is conservative, so culling never changes the image: the glyph's ellipsoid (what
// its SDF, exact or polygon surface lies inside) or, for bare boxes and superquadrics, its
// box's circumscribed sphere gives a screen rectangle (exact perspective bounds, as
// ellipsoid_quad.vert computes them) and its nearest depth; the pyramid level where that
// rectangle spans at most 3×3 texels gives the farthest depth drawn anywhere under it.
// Hidden: nearest depth below that farthest depth.
#include "common/config.glsl"
#include "common/glyph.glsl"
#include "common/cull.glsl"

layout(local_size_x = 64) in;

layout(push_constant) uniform Push {
    CullParams p;
    uint phase;
    uint box_bounds;  // 1: bound the glyph's box (bare boxes, superquadrics), 0: its ellipsoid
    uint keep_origins;  // 1: write each listed slot's record index (effects: maps, ids)
} push;

// Appends record `i` to the draw list: early from the front, late from the back.
void list_glyph(CullParams p, uint i, uint count, bool early) {
    uint slot;
    if (early) {
        slot = atomicAdd(p.draws.early_instance_count, 1u);
    } else {
        slot = count - 1u - atomicAdd(p.draws.late_instance_count, 1u);
        atomicMin(p.draws.late_first_instance, slot);
    }
    p.list.w[2u * slot] = p.src.w[2u * i];
    p.list.w[2u * slot + 1u] = p.src.w[2u * i + 1u];
    if (push.keep_origins != 0u) p.origins.f[slot] = i;
}

void main() {
    CullParams p = push.p;
    // Whole vectors into locals first (lavapipe 22.3 misread some single components through a
    // buffer reference).
    uvec4 size_count = p.size_count;
    uint count = size_count.z;
    uint i = LINEAR_GROUP * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (i >= count) return;
    Flags visible = p.visible;
    bool was_visible = visible.f[i] != 0u;
    if (push.phase == 0u) {
        if (was_visible) list_glyph(p, i, count, true);
        return;
    }

    uvec4 w0 = p.src.w[2u * i], w1 = p.src.w[2u * i + 1u];
    vec3 center = uintBitsToFloat(w0.xyz);
    vec3 radii = unpack_radii(uintBitsToFloat(w0.w), uvec2(w1.x & 0xFFFFu, w1.x >> 16));
    vec4 eye_near = p.eye_near;
    vec3 f = p.forward.xyz;
    mat4 vp = p.view_proj;
    vec3 row0 = vec3(vp[0][0], vp[1][0], vp[2][0]);
    vec3 row1 = vec3(vp[0][1], vp[1][1], vp[2][1]);
    vec3 c = center - eye_near.xyz;
    float near = eye_near.w;
    float z = dot(f, c);
    // The bounded shape as c + M s, |s| ≤ 1: the ellipsoid itself (M = R Λ; what the sdf,
    // analytic and polygon glyphs show lies inside it), or for bare boxes and superquadrics,
    // which fill their box, the box's circumscribed sphere (M = |1.02 radii| I).
    vec3 m_u, m_v, m_f;
    if (push.box_bounds == 0u) {
        mat3 Rt = transpose(rotation_matrix(unpack_rotation(w1.yz)));
        m_u = radii * (Rt * row0);
        m_v = radii * (Rt * row1);
        m_f = radii * (Rt * f);
    } else {
        float R = length(radii) * BOX_MARGIN;
        m_u = R * row0;
        m_v = R * row1;
        m_f = R * f;
    }
    float extent_f = length(m_f);  // half depth extent along the view direction
    bool vis;
    if (z + extent_f < near) {
        vis = false;                 // wholly behind the near plane
    } else if (z - extent_f <= near * 1.001) {
        vis = true;                  // reaches the near plane: no bounded rectangle
    } else {
        // The exact rectangle of ellipsoid_quad.vert (sums of squares, no cancellation);
        // orthographic: the centre ± the shape's support along each row.
        float c_u = dot(row0, c), c_v = dot(row1, c);
        vec4 rect;
        if (ORTHOGRAPHIC == 1u) {
            vec2 h = vec2(length(m_u), length(m_v));
            rect = vec4(c_u - h.x, c_v - h.y, c_u + h.x, c_v + h.y);
        } else {
            float A = (z - extent_f) * (z + extent_f);
            vec3 wu = z * m_u - c_u * m_f, wv = z * m_v - c_v * m_f;
            vec3 xu = cross(m_u, m_f), xv = cross(m_v, m_f);
            float hu = sqrt(dot(xu, xu) + dot(wu, wu)), hv = sqrt(dot(xv, xv) + dot(wv, wv));
            float Bu = c_u * z - dot(m_u, m_f), Bv = c_v * z - dot(m_v, m_f);
            rect = vec4(Bu - hu, Bv - hv, Bu + hu, Bv + hv) / A;
        }
        vec2 size = vec2(size_count.xy);
        // Pixels whose centres may lie inside (and one of slack each side for rounding).
        vec2 lo = floor((rect.xy + 1.0) * 0.5 * size - 0.5) - 1.0;
        vec2 hi = ceil((rect.zw + 1.0) * 0.5 * size - 0.5) + 1.0;
        if (any(greaterThan(lo, size - 1.0)) || any(lessThan(hi, vec2(0.0)))) {
            vis = false;             // off screen
        } else {
            uvec2 a = uvec2(clamp(lo, vec2(0.0), size - 1.0));
            uvec2 b = uvec2(clamp(hi, vec2(0.0), size - 1.0));
            uvec2 span = b - a + 1u;
            // The level where the rectangle spans at most 3×3 texels: 2^(L+1) ≥ extent.
            uint extent = max(span.x, span.y);
            uint L = extent <= 2u ? 0u : uint(findMSB(extent - 1u));
            L = min(L, size_count.w - 1u);
            uvec4 level = p.level[L];
            uvec2 ta = a >> L, tb = min(b >> L, level.yz - 1u);
            Floats pyr = p.pyramid;
            float farthest = 1.0;
            for (uint y = ta.y; y <= tb.y; ++y) {
                for (uint x = ta.x; x <= tb.x; ++x) {
                    farthest = min(farthest, pyr.v[level.x + y * level.y + x]);
                }
            }
            // Reversed-Z depth of the shape's nearest point (a little nearer, for rounding;
            // orthographic: config.glsl's affine depth, 1e-5 of the depth range per unit of
            // depth nearer).
            float nearest;
            if (ORTHOGRAPHIC == 1u) {
                float slope = length(vec3(vp[0][2], vp[1][2], vp[2][2]));  // 1/(far − near)
                nearest = ortho_depth_of(vp, eye_near.xyz, f, z - extent_f)
                          + 1e-5 * slope * max(abs(z), extent_f);
            } else {
                nearest = near / ((z - extent_f) * (1.0 - 1e-5));
            }
            vis = nearest >= farthest;
        }
    }
    if (vis && !was_visible) list_glyph(p, i, count, false);
    visible.f[i] = vis ? 1u : 0u;
}

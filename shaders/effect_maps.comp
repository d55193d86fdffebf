#version 450
// Each glyph's effect map (common/effects.glsl), once per scene: ambient occlusion and soft
// shadow visibility at (N + 1)² points of its surface, from the glyphs its neighbour list names
// (engine: render::effect_maps, which lists every glyph whose grown bounding sphere a query
// can reach). The definitions are scene::effects'; here they are evaluated with AO_TAPS
// midpoint taps along the normal and, per neighbour, SHADOW_SAMPLES samples along the light
// (denser near the surface) refined by golden-section search around the smallest; the shadow
// a glyph casts on itself is left to the shaders (exact per pixel). The buffer starts with the
// light and the penumbra sharpness (EFFECT_MAPS_HEADER words) for the vertex stages.
// One invocation computes one map vertex and ORs it into the (one or two) words that hold it;
// the buffer is cleared first.
#include "common/config.glsl"
#include "common/glyph.glsl"
#include "common/splat.glsl"
#include "common/effects.glsl"

layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer Words {
    uint w[];
};
layout(buffer_reference, std430, buffer_reference_align = 4) buffer MapsOut {
    uint w[];
};

layout(push_constant) uniform Push {
    Instances instances;
    Words offsets;     // glyph g's neighbours are list[offsets[g] .. offsets[g + 1]]
    Words list;
    MapsOut maps;
    vec4 light_cap;    // xyz unit direction towards the light, w the distance cap
    vec4 reach;        // x AO reach D, y shadow reach T, z penumbra k
    uvec4 counts;      // x glyphs, y map resolution N, z effects (1 AO, 2 shadows)
} push;

const uint AO_TAPS = 8u;
const uint SHADOW_SAMPLES = 24u;
const uint REFINE_STEPS = 6u;

// Quilez's ellipsoid distance estimate k0(k0 − 1)/k1 at y (glyph frame), written as
// (k0 − 1)·r_min·|w|/|w∘ρ| (w = ŷ∘ρ, ρ = r_min/r) so that no square of a radius over- or
// underflows for glyphs of very different sizes.
float glyph_distance(vec3 y, vec3 r) {
    float len = length(y);
    float r_min = min(min(r.x, r.y), r.z);
    if (!(len > 0.0)) return -r_min;
    vec3 rho = r_min / r;
    vec3 w = (y / len) * rho;
    float k0 = length(y / r);
    return (k0 - 1.0) * r_min * length(w) / max(length(w * rho), 1e-37);
}

float segment_distance(vec3 p, vec3 a, vec3 b) {
    vec3 ab = b - a;
    float len2 = dot(ab, ab);
    float s = len2 > 0.0 ? clamp(dot(p - a, ab) / len2, 0.0, 1.0) : 0.0;
    return length(p - (a + s * ab));
}

// Shadow ratio k·d/t of neighbour (rel, R, r) at distance t along the light from p, or 1 where
// the point is beyond its reach.
float shadow_ratio(vec3 p, vec3 rel, mat3 Rt, vec3 r, float reach, float t) {
    vec3 x = p + t * push.light_cap.xyz;
    if (length(x - rel) > reach) return 1.0;
    return push.reach.z * glyph_distance(Rt * (x - rel), r) / t;
}

// (AO factor, S) at map vertex v of glyph `self`.
vec2 evaluate(uint self, Glyph gi, uint v, uint n, bool want_ao, bool want_shadows) {
    uint row = n + 1u;
    vec2 e = vec2(float(v % row), float(v / row)) * (2.0 / float(n)) - 1.0;
    vec3 u = oct_decode(e);
    // Positions relative to this glyph's centre (f32 precision where it matters).
    vec3 p = gi.R * (gi.radii * u);
    vec3 nrm = normalize(gi.R * (u / gi.radii));
    float D = push.reach.x, T = push.reach.y, cap = push.light_cap.w;
    float d_tap[AO_TAPS];
    for (uint k = 0u; k < AO_TAPS; ++k) d_tap[k] = cap;
    float s_min = 1.0;
    uint first = push.offsets.w[self], last = push.offsets.w[self + 1u];
    for (uint a = first; a < last; ++a) {
        uint j = push.list.w[a];
        Glyph gj = load_glyph(push.instances, j);
        vec3 rel = gj.center - gi.center;
        float reach = max(max(gj.radii.x, gj.radii.y), gj.radii.z) + cap;
        mat3 Rt = transpose(gj.R);
        // The lists hold the other glyphs only: a glyph neither occludes itself (convex) nor
        // is in its own map's shadow (the shaders compute that exactly per pixel,
        // effects.glsl: own_shadow).
        if (want_ao && segment_distance(rel, p, p + D * nrm) <= reach) {
            for (uint k = 0u; k < AO_TAPS; ++k) {
                vec3 x = p + (D * (float(k) + 0.5) / float(AO_TAPS)) * nrm;
                if (length(x - rel) <= reach) {
                    d_tap[k] = min(d_tap[k], glyph_distance(Rt * (x - rel), gj.radii));
                }
            }
        }
        if (want_shadows && segment_distance(rel, p, p + T * push.light_cap.xyz) <= reach) {
            float best = 1.0;
            uint best_m = 0u;
            for (uint m = 0u; m < SHADOW_SAMPLES; ++m) {
                float q = float(m + 1u) / float(SHADOW_SAMPLES);
                float ratio = shadow_ratio(p, rel, Rt, gj.radii, reach, T * q * q);
                if (ratio < best) {
                    best = ratio;
                    best_m = m;
                }
            }
            if (best < 1.0) {
                // Golden-section search between the smallest sample's neighbours.
                float qa = float(best_m) / float(SHADOW_SAMPLES);
                float qb = float(best_m + 2u) / float(SHADOW_SAMPLES);
                float lo = T * qa * qa, hi = min(T * qb * qb, T);
                lo = max(lo, 1e-3 * T / float(SHADOW_SAMPLES * SHADOW_SAMPLES));
                const float G = 0.381966;
                float x1 = lo + G * (hi - lo), x2 = hi - G * (hi - lo);
                float f1 = shadow_ratio(p, rel, Rt, gj.radii, reach, x1);
                float f2 = shadow_ratio(p, rel, Rt, gj.radii, reach, x2);
                for (uint it = 0u; it < REFINE_STEPS; ++it) {
                    if (f1 < f2) {
                        hi = x2; x2 = x1; f2 = f1;
                        x1 = lo + G * (hi - lo);
                        f1 = shadow_ratio(p, rel, Rt, gj.radii, reach, x1);
                    } else {
                        lo = x1; x1 = x2; f1 = f2;
                        x2 = hi - G * (hi - lo);
                        f2 = shadow_ratio(p, rel, Rt, gj.radii, reach, x2);
                    }
                }
                best = min(best, min(f1, f2));
            }
            s_min = min(s_min, best);
        }
    }
    float occ = 0.0;
    for (uint k = 0u; k < AO_TAPS; ++k) {
        float h = D * (float(k) + 0.5) / float(AO_TAPS);
        occ += max(0.0, h - d_tap[k]);
    }
    occ *= 2.0 / (D * float(AO_TAPS));
    float ao = 1.0 - clamp(occ, 0.0, 1.0);
    float s = clamp(s_min, 0.0, 1.0);
    // A degenerate glyph (NaN anywhere) gets no effect rather than a dark speckle.
    if (isnan(ao)) ao = 1.0;
    if (isnan(s)) s = 1.0;
    return vec2(ao, s);
}

void main() {
    uint id = LINEAR_GROUP * 64u + gl_LocalInvocationID.x;
    uint n = push.counts.y;
    uint row = n + 1u;
    uint vertices = row * row;
    uint self = id / vertices;
    if (self >= push.counts.x) return;
    uint v = id % vertices;
    bool want_ao = (push.counts.z & 1u) != 0u;
    bool want_shadows = (push.counts.z & 2u) != 0u;
    Glyph gi = load_glyph(push.instances, self);
    vec2 f = evaluate(self, gi, v, n, want_ao, want_shadows);
    uvec2 q = uvec2(round(clamp(f, 0.0, 1.0) * 255.0));
    uint packed = q.x | (q.y << 8u);
    uint i = v % row, j = v / row;
    uint base = EFFECT_MAPS_HEADER + self * effect_map_words(n) + j * n;
    // First of word (i, j), second of word (i − 1, j).
    if (i < n) atomicOr(push.maps.w[base + i], packed);
    if (i > 0u) atomicOr(push.maps.w[base + i - 1u], packed << 16u);
    if (id == 0u) {
        push.maps.w[0] = floatBitsToUint(push.light_cap.x);
        push.maps.w[1] = floatBitsToUint(push.light_cap.y);
        push.maps.w[2] = floatBitsToUint(push.light_cap.z);
        push.maps.w[3] = floatBitsToUint(push.reach.z);
    }
}

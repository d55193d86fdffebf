#version 450
// Each glyph's effect map (common/effects.glsl), once per scene: ambient occlusion and soft
// shadow visibility at (N + 1)² points of its surface, from the glyphs its neighbour list names
// (engine: render::effect_maps, which lists every glyph whose grown bounding sphere a query
// can reach). The definitions are scene::effects'; here they are evaluated with AO_TAPS
// midpoint taps along the normal and, per neighbour, SHADOW_SAMPLES samples along the light
// (denser near the surface) refined by golden-section search around the smallest; the shadow
// a glyph casts on itself is left to the shaders (exact per pixel). The buffer starts with the
// light, the penumbra sharpness and the first cone's map index (EFFECT_MAPS_HEADER words) for
// the vertex stages. Maps 0 .. cones are the ellipsoids' (instance order), then the cones'; a
// list entry with CONE_ENTRY set names a cone. A cone's map also holds what its other nappe
// casts (the cone is not convex; each nappe is).
// One invocation computes one map vertex and ORs it into the (one or two) words that hold it;
// the buffer is cleared first.
#include "common/config.glsl"
#include "common/glyph.glsl"
#include "common/splat.glsl"
#include "common/effects.glsl"
#include "common/cone.glsl"

layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer Words {
    uint w[];
};
layout(buffer_reference, std430, buffer_reference_align = 4) buffer MapsOut {
    uint w[];
};

layout(push_constant) uniform Push {
    Instances instances;
    ConeRecords cones;
    Words offsets;     // map g's neighbours are list[offsets[g] .. offsets[g + 1]]
    Words list;
    MapsOut maps;
    vec4 light_cap;    // xyz unit direction towards the light, w the distance cap
    vec4 reach;        // x AO reach D, y shadow reach T, z penumbra k
    uvec4 counts;      // x maps (ellipsoids + cones), y map resolution N, z effects (1 AO, 2
                       // shadows), w ellipsoids (the first cone's map)
} push;

// A list entry naming a cone (engine: render::effect_maps::CONE_ENTRY).
const uint CONE_ENTRY = 0x80000000u;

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

// What occludes and shadows a map's points: a glyph (relative to the map's glyph, in its own
// frame: Rt), its bounding radius grown by the distance cap (`reach`), and its kind: an
// ellipsoid (shape: its radii), a cone (shape: half-size s, cos θ, sin θ), or one nappe of a
// cone (the map's own cone's other nappe: +1 the y ≥ 0 one, −1 the other, in `nappe`).
struct Occluder {
    vec3 rel;
    mat3 Rt;
    vec3 shape;
    float reach;
    bool cone;
    float nappe;  // 0: the whole cone
};

// Cone distance estimate max(f_C, f_B) (cone_sdf.frag, scene::effects::cone_distance); of one
// nappe (convex: each term a convex lower bound), max(|(x, z)| cos θ − σy sin θ, −σy, f_B).
float cone_distance(vec3 y, vec3 shape, float nappe) {
    float rho = length(y.xz);
    float fb = length(max(abs(y) - vec3(shape.x), 0.0));
    if (nappe == 0.0) return max(rho * shape.y - abs(y.y) * shape.z, fb);
    return max(max(rho * shape.y - nappe * y.y * shape.z, -nappe * y.y), fb);
}

float occluder_distance(Occluder o, vec3 x) {
    vec3 y = o.Rt * (x - o.rel);
    return o.cone ? cone_distance(y, o.shape, o.nappe) : glyph_distance(y, o.shape);
}

Occluder ellipsoid_occluder(Glyph g, vec3 origin, float cap) {
    return Occluder(g.center - origin, transpose(g.R), g.radii,
                    max(max(g.radii.x, g.radii.y), g.radii.z) + cap, false, 0.0);
}

// A cone record's centre, rotation and shape (s, cos θ, sin θ).
void load_cone(uint c, out vec3 center, out mat3 R, out vec3 shape) {
    ConeRecord r = push.cones.c[c];
    center = r.center;
    R = cone_rotation(r);
    shape = cone_shape(r);
}

// scene::effects::cone_bounding_radius.
float cone_bound(vec3 shape) {
    return shape.x * min(1.0 / shape.y, 1.7320508);
}

// Shadow ratio k·d/t of occluder o at distance t along the light from p, or 1 where the point
// is beyond its reach.
float shadow_ratio(vec3 p, Occluder o, float t) {
    vec3 x = p + t * push.light_cap.xyz;
    if (length(x - o.rel) > o.reach) return 1.0;
    return push.reach.z * occluder_distance(o, x) / t;
}

// (AO factor, S) at point p (relative to the map's glyph's centre) with unit normal nrm, from
// the map's neighbour list [first, last) and, for a cone, `own`: its other nappe.
vec2 evaluate(uint first, uint last, vec3 origin, vec3 p, vec3 nrm, bool has_own, Occluder own,
              bool want_ao, bool want_shadows) {
    float D = push.reach.x, T = push.reach.y, cap = push.light_cap.w;
    float d_tap[AO_TAPS];
    for (uint k = 0u; k < AO_TAPS; ++k) d_tap[k] = cap;
    float s_min = 1.0;
    uint end = has_own ? last + 1u : last;
    for (uint a = first; a < end; ++a) {
        Occluder o = own;
        if (a < last) {
            uint j = push.list.w[a];
            if ((j & CONE_ENTRY) != 0u) {
                vec3 center, shape;
                mat3 R;
                load_cone(j & ~CONE_ENTRY, center, R, shape);
                o = Occluder(center - origin, transpose(R), shape, cone_bound(shape) + cap, true,
                             0.0);
            } else {
                o = ellipsoid_occluder(load_glyph(push.instances, j), origin, cap);
            }
        }
        // The lists hold the other glyphs only: an ellipsoid neither occludes itself (convex)
        // nor is in its own map's shadow (the shaders compute that exactly per pixel,
        // effects.glsl: own_shadow); a cone's own nappe likewise, its other one is `own`.
        if (want_ao && segment_distance(o.rel, p, p + D * nrm) <= o.reach) {
            for (uint k = 0u; k < AO_TAPS; ++k) {
                vec3 x = p + (D * (float(k) + 0.5) / float(AO_TAPS)) * nrm;
                if (length(x - o.rel) <= o.reach) {
                    d_tap[k] = min(d_tap[k], occluder_distance(o, x));
                }
            }
        }
        if (want_shadows && segment_distance(o.rel, p, p + T * push.light_cap.xyz) <= o.reach) {
            float best = 1.0;
            uint best_m = 0u;
            for (uint m = 0u; m < SHADOW_SAMPLES; ++m) {
                float q = float(m + 1u) / float(SHADOW_SAMPLES);
                float ratio = shadow_ratio(p, o, T * q * q);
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
                float f1 = shadow_ratio(p, o, x1);
                float f2 = shadow_ratio(p, o, x2);
                for (uint it = 0u; it < REFINE_STEPS; ++it) {
                    if (f1 < f2) {
                        hi = x2; x2 = x1; f2 = f1;
                        x1 = lo + G * (hi - lo);
                        f1 = shadow_ratio(p, o, x1);
                    } else {
                        lo = x1; x1 = x2; f1 = f2;
                        x2 = hi - G * (hi - lo);
                        f2 = shadow_ratio(p, o, x2);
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
    vec2 e = vec2(float(v % row), float(v / row)) * (2.0 / float(n)) - 1.0;
    // Positions relative to this glyph's centre (f32 precision where it matters).
    vec3 origin, p, nrm;
    Occluder own;
    bool is_cone = self >= push.counts.w;
    if (is_cone) {
        mat3 R;
        vec3 shape, q, m;
        load_cone(self - push.counts.w, origin, R, shape);
        cone_map_point(e, shape.x, shape.yz, q, m);
        p = R * q;
        nrm = R * m;
        own = Occluder(vec3(0.0), transpose(R), shape, cone_bound(shape) + push.light_cap.w,
                       true, e.x < 0.0 ? 1.0 : -1.0);
    } else {
        Glyph gi = load_glyph(push.instances, self);
        vec3 u = oct_decode(e);
        origin = gi.center;
        p = gi.R * (gi.radii * u);
        nrm = normalize(gi.R * (u / gi.radii));
        own = ellipsoid_occluder(gi, origin, 0.0);
    }
    uint first = push.offsets.w[self], last = push.offsets.w[self + 1u];
    vec2 f = evaluate(first, last, origin, p, nrm, is_cone, own, want_ao, want_shadows);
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
        push.maps.w[4] = push.counts.w;
    }
}

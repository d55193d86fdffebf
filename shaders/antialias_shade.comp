#version 450
// Antialiasing, second compute pass (README, "Antialiasing"; engine: render::antialias): each
// silhouette pixel antialias_classify.comp listed is cast again. AA_SAMPLES rays through it (a
// Hammersley set) are intersected exactly with every glyph of its 3×3 neighbourhood (ray ∩
// ellipsoid in its unit-sphere frame, as ellipsoid_analytic.frag; with AA_CONES, a scene's
// cones too: ray ∩ double cone ∩ box), each sample's nearest hit
// shaded as the glyph pass shades it (with its ambient occlusion and shadows), what is behind
// the glyphs (the background colour, or the slice underlay as drawn) where none is hit, and
// the mean written into the colour target. No sorting: each sample finds its own nearest
// surface, so edges over the background, over other glyphs and where glyphs cut each other
// are all blended right. Depth and the debug attachment (accuracy) stay
// what the glyph pass wrote at the centre.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_EXT_control_flow_attributes : require
#include "common/config.glsl"
#include "common/glyph.glsl"
#include "common/splat.glsl"
#include "common/antialias.glsl"
#ifdef EFFECT_MAPS
#include "common/effects.glsl"
#endif

layout(local_size_x = 64) in;

// The colour target (engine: render::target, created with STORAGE usage for antialiasing).
layout(set = 0, binding = 0, rgba8) uniform writeonly image2D target;

#ifdef AA_CONES
#include "common/cone.glsl"
#endif

// engine: render::antialias::ShadePush (128 bytes: the most every device takes).
layout(push_constant) uniform Shade {
    vec4 eye_near;    // eye (relative to the scene origin), near-plane distance
    vec4 forward;     // unit view direction; w: width (u32 bits)
    vec4 right;       // x-extent per NDC unit (right·tan·aspect, or right·half width); w: height
    vec4 up;          // y-extent per NDC unit (up·tan, or up·half height); w: samples
    vec4 background;  // rgb; w: the effect maps' resolution (u32 bits)
    Instances instances;
    AaIds ids;
#ifdef EFFECT_MAPS
    EffectMaps effect_maps;
#else
    uint64_t no_effect_maps;
#endif
    AaSilhouettes list;
    uint64_t behind;  // AaBehind, 0: the background colour is behind every glyph
#ifdef AA_CONES
    ConeRecords cones;  // the scene's cones (ids with AA_CONE set)
#else
    uint64_t no_cones;
#endif
} frame;

#include "common/shading.glsl"

// Shaded samples per silhouette pixel (engine: Effects::aa): a specialisation constant, so the
// sample loop unrolls and each sample's nearest hit lives in registers (arrays indexed at run
// time live in memory on lavapipe, one gather per lane and access).
layout(constant_id = 0) const uint AA_SAMPLES = 8u;

// One glyph of the neighbourhood, in its unit-sphere frame: the ray through pixel offset
// (x, y) from the centre starts at o + x·ox + y·oy and runs along d + x·dx + y·dy (one of the
// two pairs is zero: perspective rays share the eye, orthographic ones the direction).
struct Candidate {
    vec3 o, ox, oy;
    vec3 d, dx, dy;
    vec3 radii;
    vec3 color;
#ifdef EFFECT_SHADOWS
    vec4 light_local;  // the light in the glyph frame (w: penumbra k)
#endif
    uint glyph;
};

Candidate candidate(uint glyph, vec3 origin, vec3 dir, vec3 step_x, vec3 step_y) {
    Glyph g = load_glyph(frame.instances, glyph);
    mat3 Rt = transpose(g.R);
    vec3 inv_r = 1.0 / g.radii;
    Candidate c;
    c.o = (Rt * (origin - g.center)) * inv_r;
    c.d = (Rt * dir) * inv_r;
    vec3 sx = (Rt * step_x) * inv_r, sy = (Rt * step_y) * inv_r;
    if (ORTHOGRAPHIC == 1u) {
        c.ox = sx; c.oy = sy; c.dx = vec3(0.0); c.dy = vec3(0.0);
    } else {
        c.ox = vec3(0.0); c.oy = vec3(0.0); c.dx = sx; c.dy = sy;
    }
    c.radii = g.radii;
    c.color = g.color;
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(frame.effect_maps);
    c.light_local = vec4(Rt * light.xyz, light.w);
#endif
    c.glyph = glyph;
    return c;
}

#ifdef AA_CONES
// One cone of the neighbourhood, in its own frame (local y: the axis; rotated, not scaled, so
// distances along the ray are the same parameter as the ellipsoids'): radii holds the box's
// half size s, cos θ and sin θ.
Candidate cone_candidate(uint record, vec3 origin, vec3 dir, vec3 step_x, vec3 step_y) {
    ConeRecord r = frame.cones.c[record];
    mat3 Rt = transpose(cone_rotation(r));
    Candidate c;
    c.o = Rt * (origin - r.center);
    c.d = Rt * dir;
    vec3 sx = Rt * step_x, sy = Rt * step_y;
    if (ORTHOGRAPHIC == 1u) {
        c.ox = sx; c.oy = sy; c.dx = vec3(0.0); c.dy = vec3(0.0);
    } else {
        c.ox = vec3(0.0); c.oy = vec3(0.0); c.dx = sx; c.dy = sy;
    }
    c.radii = cone_shape(r);
    c.color = unpackUnorm4x8(r.color).rgb;
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(frame.effect_maps);
    c.light_local = vec4(Rt * light.xyz, light.w);
#endif
#ifdef EFFECT_MAPS
    c.glyph = effect_cone_base(frame.effect_maps) + record;  // its map
#else
    c.glyph = record | AA_CONE;
#endif
    return c;
}

// A cone candidate's shaded colour at its hit q (cone frame) with unit normal n, seen along
// the ray at offset xy, with its map's effects (cone_sdf.frag).
vec3 cone_color(Candidate c, vec2 xy, vec3 q, vec3 n, bool cut) {
    vec3 color = shade(c.color, n, -normalize(c.d + xy.x * c.dx + xy.y * c.dy));
#ifdef EFFECT_MAPS
    if (cut) return color;
#ifdef EFFECT_SHADOWS
    vec4 light_local = c.light_local;
#else
    vec4 light_local = vec4(0.0);
#endif
    vec2 e = cone_map_coords(q, c.radii.x, c.radii.yz);
    float f = pipeline_effect_factor_at(frame.effect_maps, floatBitsToUint(frame.background.w),
                                        c.glyph, e, n, light_local);
    color = distinct_from_background(color * f);
#endif
    return color;
}

// The exact first surface of the double cone {|(x, z)| cos θ ≤ |y| sin θ} ∩ [−s, s]³ along the
// ray at pixel offset xy, as cone_sdf.frag marches it (accuracy::exact::intersect_cone in
// f64): the ray's stretch inside the box from the near plane on; its start if that lies in the
// cone (a cap, or the eye inside), else the first root of the cone's quadric after it. Returns
// the distance, or -1; n: the unit normal there (cone frame).
float cone_hit(Candidate c, vec2 xy, out vec3 n, out bool cut) {
    vec3 o = c.o + xy.x * c.ox + xy.y * c.oy;
    vec3 d = c.d + xy.x * c.dx + xy.y * c.dy;
    float hs = c.radii.x;
    n = vec3(0.0);
    cut = false;
    float t0 = frame.eye_near.w, t1 = 3.4e38;
    int face = -1;
    [[unroll]] for (int k = 0; k < 3; ++k) {
        if (d[k] == 0.0) {
            if (abs(o[k]) > hs) return -1.0;
        } else {
            float a = (-hs - o[k]) / d[k], b = (hs - o[k]) / d[k];
            if (min(a, b) > t0) {
                t0 = min(a, b);
                face = k;
            }
            t1 = min(t1, max(a, b));
        }
    }
    if (t0 > t1) return -1.0;
    // f(p) = cos²θ (x² + z²) − sin²θ y², ≤ 0 inside; along the ray qa t² + qb t + qc.
    vec3 w = vec3(c.radii.y * c.radii.y, -c.radii.z * c.radii.z, c.radii.y * c.radii.y);
    vec3 p = o + t0 * d;
    float t = -1.0;
    if (dot(w * p, p) <= 0.0) {
        t = t0;
        n = face >= 0 ? vec3(equal(ivec3(face), ivec3(0, 1, 2))) * sign(p) : -d;
        cut = face < 0;  // the near plane cuts the solid: no surface, no effects
    } else {
        float qa = dot(w * d, d), qb = 2.0 * dot(w * o, d), qc = dot(w * o, o);
        float disc = qb * qb - 4.0 * qa * qc;
        if (qa != 0.0 && disc >= 0.0) {
            // The roots without cancellation: r/qa and qc/r.
            float r = -0.5 * (qb + (qb >= 0.0 ? 1.0 : -1.0) * sqrt(disc));
            float ra = r / qa, rb = r != 0.0 ? qc / r : ra;
            float first = min(ra, rb) > t0 ? min(ra, rb) : max(ra, rb);
            if (first > t0 && first <= t1) t = first;
        } else if (qa == 0.0 && qb != 0.0 && -qc / qb > t0 && -qc / qb <= t1) {
            t = -qc / qb;
        }
        if (t < 0.0) return -1.0;
        p = o + t * d;
        // The gradient of |(x, z)| cos θ − |y| sin θ.
        vec2 radial = p.xz / max(length(p.xz), 1e-30) * c.radii.y;
        n = vec3(radial.x, -(p.y >= 0.0 ? 1.0 : -1.0) * c.radii.z, radial.y);
    }
    n = normalize(n);
    return t;
}
#endif

// Distance (in units of the unnormalised direction: the view depth) to the candidate's
// surface along the ray at pixel offset xy, or -1: the entry, or from inside the exit, past
// the near plane. q: the hit in the unit-sphere frame.
float candidate_hit(Candidate c, vec2 xy, out vec3 q) {
    vec3 o = c.o + xy.x * c.ox + xy.y * c.oy;
    vec3 d = c.d + xy.x * c.dx + xy.y * c.dy;
    float a = dot(d, d);
    float s_closest = -dot(o, d) / a;
    vec3 foot = o + s_closest * d;
    float h2 = 1.0 - dot(foot, foot);
    q = vec3(0.0);
    if (h2 < 0.0) return -1.0;
    float half_chord = sqrt(h2 / a);
    float near = frame.eye_near.w;
    float s = s_closest - half_chord >= near ? s_closest - half_chord : s_closest + half_chord;
    if (s < near) return -1.0;
    q = o + s * d;
    return s;
}

// The candidate's shaded colour at unit-frame hit q seen along the ray at offset xy.
vec3 candidate_color(Candidate c, vec2 xy, vec3 q) {
    vec3 n = normalize(q / c.radii);  // glyph-frame normal ∝ Λ⁻¹q
    vec3 d = (c.d + xy.x * c.dx + xy.y * c.dy) * c.radii;
    vec3 color = shade(c.color, n, -normalize(d));
#ifdef EFFECT_MAPS
#ifdef EFFECT_SHADOWS
    vec4 light_local = c.light_local;
#else
    vec4 light_local = vec4(0.0);
#endif
    float f = pipeline_effect_factor(frame.effect_maps, floatBitsToUint(frame.background.w),
                                     c.glyph, q, n, light_local);
    color = distinct_from_background(color * f);
#endif
    return color;
}

// Sample i's offset from the pixel centre: Hammersley (x stratified, y the base-2 radical
// inverse of i), centred on the pixel.
vec2 sample_offset(uint i) {
    return vec2((float(i) + 0.5) / float(AA_SAMPLES),
                float(bitfieldReverse(i)) * 2.3283064e-10 + 0.5 / float(AA_SAMPLES)) - 0.5;
}

// Listed pixel `pixel` (row-major index), recast and written.
void shade_pixel(uint pixel, uvec2 size) {
    ivec2 p = ivec2(pixel % size.x, pixel / size.x);
    // The neighbourhood's glyph ids (record + 1; 0: none), and which are the first of their
    // value and not 0: the candidates.
    uint ids[9];
    [[unroll]] for (int k = 0; k < 9; ++k) {
        ivec2 q = clamp(p + ivec2(k % 3 - 1, k / 3 - 1), ivec2(0), ivec2(size) - 1);
        ids[k] = frame.ids.w[2u * (uint(q.y) * size.x + uint(q.x))];
    }
    uint firsts = 0u;
    [[unroll]] for (int k = 0; k < 9; ++k) {
        bool first = ids[k] != 0u;
        [[unroll]] for (int j = 0; j < k; ++j) first = first && ids[j] != ids[k];
        if (first) firsts |= 1u << k;
    }

    // The centre's ray and its change per pixel, in world units (scene origin relative).
    vec2 ndc = (vec2(p) + 0.5) / vec2(size) * 2.0 - 1.0;
    ndc.y = -ndc.y;
    vec3 step_x = frame.right.xyz * (2.0 / float(size.x));
    vec3 step_y = -frame.up.xyz * (2.0 / float(size.y));
    vec3 origin = frame.eye_near.xyz, dir = frame.forward.xyz;
    vec3 across = ndc.x * frame.right.xyz + ndc.y * frame.up.xyz;
    if (ORTHOGRAPHIC == 1u) origin += across; else dir += across;

    // What a sample that hits no glyph shows: the slice underlay as drawn at this pixel (a
    // copy taken before the glyphs), or the background colour.
    vec3 back = frame.background.rgb;
    if (frame.behind != 0ul) back = unpackUnorm4x8(AaBehind(frame.behind).px[pixel]).rgb;

    // Each sample's nearest hit so far and its colour (what is behind until one is hit).
    float best[AA_SAMPLES];
    vec3 color[AA_SAMPLES];
    [[unroll]] for (uint i = 0u; i < AA_SAMPLES; ++i) {
        best[i] = 3.4e38;
        color[i] = back;
    }
    while (firsts != 0u) {
        int k = findLSB(firsts);
        firsts &= firsts - 1u;
        uint id = ids[k] - 1u;
#ifdef AA_CONES
        if ((id & AA_CONE) != 0u) {
            Candidate c = cone_candidate(id & ~AA_CONE, origin, dir, step_x, step_y);
            [[unroll]] for (uint i = 0u; i < AA_SAMPLES; ++i) {
                vec2 xy = sample_offset(i);
                vec3 n;
                bool cut;
                float s = cone_hit(c, xy, n, cut);
                if (s >= 0.0 && s < best[i]) {
                    best[i] = s;
                    vec3 q = c.o + xy.x * c.ox + xy.y * c.oy + s * (c.d + xy.x * c.dx + xy.y * c.dy);
                    color[i] = cone_color(c, xy, q, n, cut);
                }
            }
            continue;
        }
#endif
        Candidate c = candidate(id, origin, dir, step_x, step_y);
        [[unroll]] for (uint i = 0u; i < AA_SAMPLES; ++i) {
            vec2 xy = sample_offset(i);
            vec3 q;
            float s = candidate_hit(c, xy, q);
            if (s >= 0.0 && s < best[i]) {
                best[i] = s;
                color[i] = candidate_color(c, xy, q);
            }
        }
    }
    vec3 sum = vec3(0.0);
    [[unroll]] for (uint i = 0u; i < AA_SAMPLES; ++i) sum += color[i];
    imageStore(target, p, vec4(sum / float(AA_SAMPLES), 1.0));
}

void main() {
    uvec2 size = uvec2(floatBitsToUint(frame.forward.w), floatBitsToUint(frame.right.w));
    uint count = frame.list.count;
    // A grid-stride loop: the indirect dispatch counts at most the listing's max_groups
    // (engine: render::antialias::shading_groups_cap).
    uint stride = gl_NumWorkGroups.x * AA_GROUP;
    for (uint i = gl_GlobalInvocationID.x; i < count; i += stride) {
        shade_pixel(frame.list.px[i], size);
    }
}

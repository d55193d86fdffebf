#ifndef COMMON_EFFECTS_GLSL
#define COMMON_EFFECTS_GLSL
// Ambient occlusion and soft shadows (README, "Effects"; engine: scene::effects, which defines
// them): precomputed once per scene at (N + 1)² points of every glyph's surface
// (effect_maps.comp), read here by the glyph's shaders at the point they shade.
//
// A glyph's map: vertex (i, j), i, j in 0..=N, sits at octahedral coordinates (2i/N − 1,
// 2j/N − 1) of the unit-sphere frame's direction; both halves of an edge of the octahedral
// square name the same points, so bilinear interpolation is continuous across its folds. Each
// vertex is 16 bits: AO factor (low byte) and the visibility S of the light past the other
// glyphs (high byte), unorm. Word (i, j), i < N, holds vertices (i, j) and (i + 1, j): a
// lookup reads two words, one per row (per-lane loads are most of a lookup's cost on
// lavapipe; the pairs store each inner vertex twice). The buffer starts with EFFECT_MAPS_HEADER words: the light's
// direction (xyz, world) and the penumbra sharpness k, as f32 bits, then the index of the first
// cone's map (the ellipsoids' maps come first, in instance order, then the cones').
//
// A cone's map (cone frame: y the axis, box half-size s, half-angle θ) has the same layout over
// other coordinates (cone_map_point): e.y the azimuth about the axis, e.x the nappe (its sign)
// and the arc length from the apex along the nappe's outline in the half-plane of that azimuth
// (the slant to the box, the box's side face where a cone wider than 45° meets it, the cap to
// the axis) over the outline's length. The map holds what the other glyphs and the cone's other
// nappe cast; its own nappe is convex, its shadow the exact own_shadow.
//
// A glyph's shadow on itself is exact per pixel instead: the glyph is convex, so along the
// light k·d/t is smallest as t → 0, where it is k·(n·L) (own_shadow). Maps interpolate only the
// slower shadows of the neighbours.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer EffectMaps {
    uint w[];
};

const uint EFFECT_MAPS_HEADER = 8u;
const float EFFECT_PI = 3.14159265358979;

// How much of the shaded colour a full shadow takes away (engine: SHADOW_STRENGTH).
const float SHADOW_STRENGTH = 0.6;

// Octahedral coordinates in [−1, 1]² of a unit vector, and back.
vec2 oct_encode(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 e = n.xy;
    if (n.z < 0.0) e = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return e;
}
vec3 oct_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) n.xy = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return normalize(n);
}

// 32-bit words per glyph map of resolution n.
uint effect_map_words(uint n) {
    return n * (n + 1u);
}

// The two vertices of a word as (AO factor, S) each: xy the first, zw the second.
vec4 effect_pair(uint word) {
    return vec4(uvec4(word, word >> 8u, word >> 16u, word >> 24u) & 0xFFu) / 255.0;
}

// The light and k (the maps' header), read by the vertex stages.
vec4 effect_light(EffectMaps maps) {
    return vec4(uintBitsToFloat(maps.w[0]), uintBitsToFloat(maps.w[1]),
                uintBitsToFloat(maps.w[2]), uintBitsToFloat(maps.w[3]));
}

// The index of the first cone's map.
uint effect_cone_base(EffectMaps maps) {
    return maps.w[4];
}

// The outline of a cone's nappe in the half-plane of azimuth phi (direction dir = (cos, sin)
// in the cone's xz-plane), for box half-size s and cs = (cos θ, sin θ): the slant from the
// apex to height y_end (radius rho_end), then the box's side face (radius rho_max) up to s,
// then the cap back to the axis; lengths l.x, l.y, l.z.
struct ConeOutline {
    float rho_max, y_end, rho_end;
    vec3 l;
};
ConeOutline cone_outline(vec2 dir, float s, vec2 cs) {
    ConeOutline o;
    o.rho_max = s / max(abs(dir.x), abs(dir.y));
    o.y_end = min(s, o.rho_max * cs.x / cs.y);
    o.rho_end = min(o.y_end * cs.y / cs.x, o.rho_max);
    o.l = vec3(o.y_end / cs.x, s - o.y_end, o.rho_end);
    return o;
}

// The surface point p and outward unit normal nrm (cone frame) at map coordinates e.
void cone_map_point(vec2 e, float s, vec2 cs, out vec3 p, out vec3 nrm) {
    float phi = EFFECT_PI * (e.y + 1.0);
    vec2 dir = vec2(cos(phi), sin(phi));
    ConeOutline o = cone_outline(dir, s, cs);
    float a = abs(e.x) * (o.l.x + o.l.y + o.l.z);
    float side = e.x < 0.0 ? -1.0 : 1.0;
    float rho, y;
    vec3 n;
    if (a <= o.l.x) {
        rho = a * cs.y;
        y = a * cs.x;
        n = vec3(dir.x * cs.x, -cs.y, dir.y * cs.x);
    } else if (a <= o.l.x + o.l.y) {
        rho = o.rho_max;
        y = o.y_end + (a - o.l.x);
        n = abs(dir.x) >= abs(dir.y) ? vec3(sign(dir.x), 0.0, 0.0) : vec3(0.0, 0.0, sign(dir.y));
    } else {
        rho = max(o.rho_end - (a - o.l.x - o.l.y), 0.0);
        y = s;
        n = vec3(0.0, 1.0, 0.0);
    }
    p = vec3(dir.x * rho, side * y, dir.y * rho);
    nrm = vec3(n.x, side * n.y, n.z);
}

// The map coordinates of a point q on (or next to) the cone's surface (cone frame): its
// azimuth, and its place on the nearest piece of the outline.
vec2 cone_map_coords(vec3 q, float s, vec2 cs) {
    float rho = length(q.xz), y = abs(q.y);
    float phi = atan(q.z, q.x);
    if (phi < 0.0) phi += 2.0 * EFFECT_PI;
    vec2 dir = rho > 0.0 ? q.xz / rho : vec2(1.0, 0.0);
    ConeOutline o = cone_outline(dir, s, cs);
    float best = abs(rho * cs.x - y * cs.y);
    float a = clamp(rho * cs.y + y * cs.x, 0.0, o.l.x);
    float d_side = abs(rho - o.rho_max);
    if (o.l.y > 0.0 && d_side < best) {
        best = d_side;
        a = o.l.x + clamp(y - o.y_end, 0.0, o.l.y);
    }
    if (abs(y - s) < best) a = o.l.x + o.l.y + clamp(o.rho_end - rho, 0.0, o.l.z);
    float w = a / (o.l.x + o.l.y + o.l.z);
    return vec2(q.y < 0.0 ? -w : w, phi / EFFECT_PI - 1.0);
}

// The glyph's shadow on itself at unit normal n (glyph frame), the light `light_local` (xyz,
// glyph frame; w: k).
float own_shadow(vec3 n, vec4 light_local) {
    return clamp(light_local.w * dot(n, light_local.xyz), 0.0, 1.0);
}

// The colour factor at map coordinates e in [−1, 1]² (octahedral for an ellipsoid,
// cone_map_coords for a cone) of glyph map g with unit normal n (glyph frame; AO and/or
// shadows as `ao`, `shadows` say), the map bilinear between the four vertices around e.
float effect_factor_at(EffectMaps maps, uint n, uint g, vec2 e, vec3 normal, vec4 light_local,
                       bool ao, bool shadows) {
    vec2 c = (e * 0.5 + 0.5) * float(n);
    vec2 cell = min(floor(c), vec2(float(n - 1u)));
    vec2 f = clamp(c - cell, 0.0, 1.0);
    uint i = uint(cell.x), j = uint(cell.y);
    uint word = EFFECT_MAPS_HEADER + g * effect_map_words(n) + j * n + i;
    vec4 row0 = effect_pair(maps.w[word]);
    vec4 row1 = effect_pair(maps.w[word + n]);
    vec2 v = mix(mix(row0.xy, row0.zw, f.x), mix(row1.xy, row1.zw, f.x), f.y);
    float factor = 1.0;
    if (ao) factor *= v.x;
    if (shadows) factor *= 1.0 - SHADOW_STRENGTH * (1.0 - min(v.y, own_shadow(normal, light_local)));
    return factor;
}

// effect_factor_at at unit-frame direction u of an ellipsoid (any length: the octahedral map
// divides by its L1 norm).
float effect_factor(EffectMaps maps, uint n, uint g, vec3 u, vec3 normal, vec4 light_local,
                    bool ao, bool shadows) {
    return effect_factor_at(maps, n, g, oct_encode(u), normal, light_local, ao, shadows);
}

// effect_factor_at with the effects the pipeline was built for (EFFECT_AO, EFFECT_SHADOWS);
// `light_local` is read only with shadows.
float pipeline_effect_factor_at(EffectMaps maps, uint n, uint g, vec2 e, vec3 normal,
                                vec4 light_local) {
#ifdef EFFECT_AO
    const bool ao = true;
#else
    const bool ao = false;
#endif
#ifdef EFFECT_SHADOWS
    const bool shadows = true;
#else
    const bool shadows = false;
#endif
    return effect_factor_at(maps, n, g, e, normal, light_local, ao, shadows);
}

// The same at unit-frame direction u of an ellipsoid.
float pipeline_effect_factor(EffectMaps maps, uint n, uint g, vec3 u, vec3 normal,
                             vec4 light_local) {
    return pipeline_effect_factor_at(maps, n, g, oct_encode(u), normal, light_local);
}
#endif  // COMMON_EFFECTS_GLSL

#ifndef COMMON_SPLAT_GLSL
#define COMMON_SPLAT_GLSL
// The compute visibility path (`splat`): its per-frame parameters, reached through buffer
// push constants and buffer device addresses (engine: render::splat::SplatPush), and the glyph ray tests it and its
// resolve pass share, so both find the same hit for a pixel.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#include "common/config.glsl"

// One 32-byte instance record (engine: scene::glyph::EllipsoidInstance); the rotation words
// sit at byte 20, so they are read as two uints, not a uvec2.
struct InstanceRecord {
    vec3 center;
    float radius;
    uint ratios;   // two u16 ratio codes, low half first
    uint rot_lo;
    uint rot_hi;
    uint color;    // RGBA8 unorm
};
layout(buffer_reference, std430, buffer_reference_align = 16) buffer Instances {
    InstanceRecord g[];
};
// Nearest hit per pixel: floatBitsToUint(reversed-Z depth) << 32 | (glyph index + 1); 0 = none.
layout(buffer_reference, std430, buffer_reference_align = 8) buffer Visibility {
    uint64_t px[];
};
// VkDrawIndexedIndirectCommand for the glyphs too large (or too near) to splat, then the
// effects' addresses, then their indices: the raster half of the hybrid. (The addresses ride
// here because the splat's and the raster half's push constants are full: the splat reads
// them once per invocation.)
layout(buffer_reference, std430, buffer_reference_align = 8) buffer RasterList {
    uint index_count;
    uint instance_count;
    uint first_index;
    int vertex_offset;
    uint first_instance;
    uint reserved;
    uvec2 effect_maps;  // device address of the effect maps (engine: render::effect_maps); 0: none
    uvec2 aa_words;     // of antialiasing's visibility words (engine: render::antialias); 0: none
    uint list[];
};
// One flag per 16×16-pixel tile: 1 where some splatted glyph's rectangle reaches it (the
// resolve draws only those tiles).
layout(buffer_reference, std430, buffer_reference_align = 4) buffer Tiles {
    uint t[];
};
const uint TILE = 16u;
// What the splat pass pushes (engine: render::splat::SplatPush, 128 bytes): uniform values,
// where loads through a buffer address would be made once per lane on lavapipe.
struct SplatPush {
    // Rows 0, 1, 3 of the view-projection (row3.xyz: unit forward); orthographic: rows 0, 1, 2
    // (row 3 is (0, 0, 0, 1) there, row 2 the affine depth).
    vec4 row0, row1, row3;
    vec4 eye_near;          // xyz eye (relative to the scene origin), w near plane
    vec4 background;        // rgb; with effects, w: the effect maps' resolution (u32 bits)
    uvec4 size_count;       // width, height, glyph count, largest splatted area (pixels)
    Instances instances;
    Visibility vis;
    RasterList raster;
    Tiles tiles;
};

struct Glyph {
    vec3 center;
    vec3 radii;
    mat3 R;        // glyph frame -> world
    vec3 color;
};

Glyph load_glyph(Instances ins, uint i) {
    InstanceRecord r = ins.g[i];
    Glyph g;
    g.center = r.center;
    g.radii = unpack_radii(r.radius, uvec2(r.ratios & 0xFFFFu, r.ratios >> 16));
    g.R = rotation_matrix(unpack_rotation(uvec2(r.rot_lo, r.rot_hi)));
    g.color = unpackUnorm4x8(r.color).rgb;
    return g;
}

// The camera as the per-pixel tests need it, set up once per invocation from uniform values
// (lavapipe 22.3 returned wrong values for some single-component reads through a buffer
// reference, and per-pixel loads through one cost far more than arithmetic there).
struct SplatView {
    vec3 eye;
    float near;
    vec3 ray0;    // world direction through NDC (0, 0), forward component 1 (orthographic: f)
    vec3 ray_dx;  // its change per unit NDC x (orthographic: the origin's)
    vec3 ray_dy;  // per unit NDC y (Vulkan's, pointing down)
    vec2 size;
    vec2 depth_ab;  // orthographic: reversed-Z depth = a·s + b at view depth s
};

// From the view-projection matrix: clip x = sx·r·(p − eye), clip y = −sy·u·(p − eye),
// clip w = f·(p − eye), so the ray with f·d = 1 through NDC (x, y) is
// d = f + x·row0/|row0|² + y·row1/|row1|² (rows of the 3×3 part). Orthographic (`row3` is then
// row 2, a·f·(p − eye) + b with a = −1/(far − near)): the ray through NDC (x, y) is
// eye + x·row0/|row0|² + y·row1/|row1|² + s·f.
SplatView splat_view_rows(vec4 row0, vec4 row1, vec4 row3, vec4 eye_near, uvec2 size) {
    SplatView v;
    v.eye = eye_near.xyz;
    v.near = eye_near.w;
    v.ray0 = ORTHOGRAPHIC == 1u ? -normalize(row3.xyz) : row3.xyz;
    v.ray_dx = row0.xyz / dot(row0.xyz, row0.xyz);
    v.ray_dy = row1.xyz / dot(row1.xyz, row1.xyz);
    v.size = vec2(size);
    v.depth_ab = vec2(-length(row3.xyz), dot(row3.xyz, v.eye) + row3.w);
    return v;
}


// The reversed-Z depth of view depth s, and back.
float splat_depth(SplatView v, float s) {
    return ORTHOGRAPHIC == 1u ? v.depth_ab.x * s + v.depth_ab.y : v.near / s;
}
float splat_view_depth(SplatView v, float depth) {
    return ORTHOGRAPHIC == 1u ? (depth - v.depth_ab.y) / v.depth_ab.x : v.near / depth;
}

// The view ray through a pixel centre: world direction whose forward component is 1, so that
// the ray parameter is the view distance.
vec3 pixel_ray(SplatView v, uvec2 pixel) {
    if (ORTHOGRAPHIC == 1u) return v.ray0;
    vec2 ndc = (vec2(pixel) + 0.5) * 2.0 / v.size - 1.0;
    return v.ray0 + ndc.x * v.ray_dx + ndc.y * v.ray_dy;
}

// Where that ray starts: the eye, or (orthographic) its point on the eye's plane.
vec3 pixel_origin(SplatView v, uvec2 pixel) {
    if (ORTHOGRAPHIC == 0u) return v.eye;
    vec2 ndc = (vec2(pixel) + 0.5) * 2.0 / v.size - 1.0;
    return v.eye + ndc.x * v.ray_dx + ndc.y * v.ray_dy;
}

// Entry of the ray o + s·d into the unit sphere (o, d in the unit-sphere frame of a glyph, the
// eye outside it), solved about the point of closest approach (stable for thin glyphs); < 0
// for a miss.
float unit_sphere_entry(vec3 o, vec3 d) {
    float a = dot(d, d);
    float s_closest = -dot(o, d) / a;
    vec3 foot = o + s_closest * d;
    float h2 = 1.0 - dot(foot, foot);
    if (h2 < 0.0) return -1.0;
    return s_closest - sqrt(h2 / a);
}

#ifndef SPLAT_MAX_STEPS
#define SPLAT_MAX_STEPS 96u
#endif
#ifndef SPLAT_HIT_EPS
#define SPLAT_HIT_EPS 1e-4
#endif

#ifndef SPLAT_MARCH_BOUND
#define SPLAT_MARCH_BOUND 2  // as ellipsoid_sdf.frag's BOUND: 0 directional, 2 segment
#endif

// The paper's march for the same ray: from where the ray enters the glyph's bounding sphere
// (1.02 × the unit sphere, inside the box the raster methods march from: on average fewer
// steps, 12 % fewer instructions at 10,000 glyphs), steps on f = |q| − 1 in the unit-sphere
// frame, stopping at the closest approach (convex glyph), one Newton step after the hit.
// The step's bound is ellipsoid_sdf.frag's: f/|d| (directional, exact sphere tracing of the
// unit sphere) or f over the rate of change of f here (segment: f is convex along the ray, so
// that rate bounds the rest of the way to the surface). Returns the ray parameter of the hit
// (< 0 for a miss) and the steps taken.
float unit_sphere_march(vec3 o, vec3 d, out uint steps) {
    steps = 0u;
    float k = length(d);
    float inv_k = 1.0 / k;  // steps multiply by it: a divide is one of the slow instructions
    float a = k * k;
    float s_closest = -dot(o, d) / a;
    vec3 closest = o + s_closest * d;
    if (dot(closest, closest) > (1.0 + SPLAT_HIT_EPS) * (1.0 + SPLAT_HIT_EPS)) return -1.0;
    float to_sphere = max(BOX_MARGIN * BOX_MARGIN - dot(closest, closest), 0.0);
    float s = max(s_closest - sqrt(to_sphere / a), 0.0);
    float s_end = s_closest + 2.0 * SPLAT_HIT_EPS / k;
    vec3 q = o + s * d;
    bool hit = false;
    for (uint i = 0u; i < SPLAT_MAX_STEPS; ++i) {
        float f = length(q) - 1.0;
        steps = i + 1u;
        if (abs(f) < SPLAT_HIT_EPS) {
            hit = true;
            break;
        }
#if SPLAT_MARCH_BOUND == 2
        // From outside (always, but for the eye within the bounding sphere's margin): the
        // rate at this point; inside, the directional bound.
        float rate = -dot(q, d) / (f + 1.0);
        float step_len = f > 0.0 ? f / max(rate, 1e-7 * k) : -f * inv_k;
#else
        float step_len = abs(f) * inv_k;
#endif
        s += step_len;
        if (s > s_end) break;
        q += step_len * d;
    }
    if (!hit) return -1.0;
    float slope = dot(q, d) / length(q);
    float f = length(q) - 1.0;
    if (abs(slope) > 1e-6 * k) {
        float ds = clamp(-f / slope, -4.0 * SPLAT_HIT_EPS / k, 4.0 * SPLAT_HIT_EPS / k);
        s += ds;
    }
    return s;
}

// What a glyph's ray tests need, set up once per glyph: the eye in its unit-sphere frame and
// the map of world directions into that frame; for glyphs that are very thin seen from where
// the eye is (|o| > 1000 in the unit-sphere frame: a λ ratio of 1e7, or a tiny glyph far
// away), also the glyph frame itself, because o + s·d then cancels catastrophically in f32.
struct GlyphRays {
    vec3 o;
    mat3 to_unit;
    bool thin;
    vec3 e;        // eye in the glyph frame (rotated, unscaled)
    mat3 Rt;       // world -> glyph frame
    vec3 radii;
};

GlyphRays glyph_rays(Glyph g, vec3 eye) {
    mat3 Rt = transpose(g.R);
    vec3 inv_r = 1.0 / g.radii;
    GlyphRays r;
    r.e = Rt * (eye - g.center);
    r.o = r.e * inv_r;
    r.to_unit = mat3(Rt[0] * inv_r, Rt[1] * inv_r, Rt[2] * inv_r);
    r.thin = dot(r.o, r.o) > 1e6;
    r.Rt = Rt;
    r.radii = g.radii;
    return r;
}

// The thin-glyph test: start where the ray enters the glyph's box (1.02 × the radii), with the
// entered face's coordinate set exactly (what the box proxies' rasterised face point gives the
// raster methods), and solve from there. `e` is the ray's origin in the glyph frame (r.e but
// for orthographic rays). Returns the view distance, or < 0.
float thin_glyph_hit(GlyphRays r, vec3 e, vec3 dir, out vec3 q, out uint steps) {
    steps = 0u;
    vec3 dl = r.Rt * dir;
    vec3 half_size = r.radii * BOX_MARGIN;
    vec3 inv = 1.0 / mix(dl, vec3(1e-30), equal(dl, vec3(0.0)));
    vec3 ta = (-half_size - e) * inv, tb = (half_size - e) * inv;
    vec3 tmin = min(ta, tb), tmax = max(ta, tb);
    float t_enter = max(max(tmin.x, tmin.y), tmin.z);
    float t_exit = min(min(tmax.x, tmax.y), tmax.z);
    if (t_enter > t_exit || t_enter < 0.0) return -1.0;
    vec3 p = e + t_enter * dl;
    vec3 face = mix(half_size, -half_size, greaterThan(dl, vec3(0.0)));
    if (t_enter == tmin.x) p.x = face.x;
    else if (t_enter == tmin.y) p.y = face.y;
    else p.z = face.z;
    vec3 inv_r = 1.0 / r.radii;
    vec3 o = p * inv_r, d = dl * inv_r;
#ifdef SPLAT_MARCH_SDF
    float s = unit_sphere_march(o, d, steps);
#else
    float s = unit_sphere_entry(o, d);
#endif
    if (s < 0.0) return -1.0;
    q = o + s * d;
    return t_enter + s;
}

// The test the splat makes per pixel, in the unit-sphere frame (not thin glyphs): the ray
// parameter of the hit, < 0 for a miss.
float unit_sphere_hit(vec3 o, vec3 d) {
#ifdef SPLAT_MARCH_SDF
    uint steps;
    return unit_sphere_march(o, d, steps);
#else
    return unit_sphere_entry(o, d);
#endif
}

// The glyph's hit along `dir` (forward component 1) from `origin` − eye (world; 0 but for
// orthographic rays): the view distance (< 0 for a miss), the hit point q in the unit-sphere
// frame and the marching steps.
float glyph_hit(GlyphRays r, vec3 from_eye, vec3 dir, out vec3 q, out uint steps) {
    vec3 e = r.e + r.Rt * from_eye;
    if (r.thin) return thin_glyph_hit(r, e, dir, q, steps);
    vec3 o = r.o + r.to_unit * from_eye;
    vec3 d = r.to_unit * dir;
#ifdef SPLAT_MARCH_SDF
    float s = unit_sphere_march(o, d, steps);
#else
    steps = 0u;
    float s = unit_sphere_entry(o, d);
#endif
    q = o + s * d;
    return s;
}
#endif  // COMMON_SPLAT_GLSL

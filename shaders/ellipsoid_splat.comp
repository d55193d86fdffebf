#version 450
// The compute visibility path: each invocation sets up one glyph, projecting its silhouette's
// bounding rectangle (the exact bounds of the projected quadric, Sigg et al. 2006); then the
// lanes of a subgroup take the subgroup's glyphs one after another, all lanes testing pixel
// centres of the same rectangle exactly (ray ∩ ellipsoid, or the paper's march with
// SPLAT_MARCH_SDF), shading each hit and keeping the nearest per pixel with a 64-bit atomicMax
// of (reversed-Z depth ‖ colour) in a visibility buffer (Schütz et al. 2021). The resolve pass
// writes each covered pixel once. Glyphs whose rectangle is large, or that reach the near plane
// (the eye inside or beside them), go to the raster list instead: drawn in the same frame,
// depth-tested against the resolved depth.
//
// Why this shape (lavapipe, where a subgroup is one 8-lane SIMD vector): each invocation costs
// a fixed set-up (thousands of instructions per vector), so one glyph per invocation, not one
// per pixel; but lanes that each walked their own glyph's pixels idled until the largest of the
// eight was done, so the pixel work is shared across the subgroup (`subgroupShuffle` hands every
// lane the glyph's set-up). It is correct for any subgroup size.
#extension GL_EXT_shader_atomic_int64 : require
#extension GL_ARB_gpu_shader_fp64 : enable
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common/glyph.glsl"
#include "common/splat.glsl"

layout(local_size_x = 64) in;

// shading.glsl reads the background from `frame` (push constants in the graphics shaders).
struct SplatFrame {
    vec4 background;
};
SplatFrame frame;
#include "common/shading.glsl"
#ifdef EFFECT_MAPS
#include "common/effects.glsl"
// The effect maps (address from the raster list's header, resolution in the background's
// alpha), read once per invocation.
EffectMaps maps;
uint map_resolution;
#endif
#ifdef EFFECT_AA
#include "common/antialias.glsl"
// Antialiasing's visibility words (address from the raster list's header): beside its own
// word (depth ‖ colour) each hit records depth ‖ glyph there, as the raster methods' fragments
// do, for the silhouette listing and shading that follow (render::antialias).
AaVisibility aa_vis;
#endif

layout(push_constant) uniform Push {
    SplatPush p;
} push;

// What the visibility buffer keeps for a hit: depth in the high word; in the low word the
// pixel's shaded colour (RGBA8: the nearest hit's colour wins with its depth, so the resolve
// fetches no glyph record), or with DEBUG_OUTPUTS the glyph index + 1 (the resolve then
// recomputes normal and steps for the debug attachment).
// With EFFECT_MAPS the colour is then scaled by the glyph's ambient occlusion and/or shadow at
// the hit (effects.glsl, as the raster methods' apply_effects): the map at unit-frame direction
// q, the glyph-frame normal Λ⁻¹q, `light_local` the light in the glyph's frame (w: k).
// The lighting needs only the cosine between the glyph-frame normal n = Λ⁻¹q and the ray's
// glyph-frame direction v = Λd: n·v = q·d, so cos = |q·d| / (|Λ⁻¹q| |Λd|), with |Λd| the
// world ray's length (a rotation away): one square root instead of two normalisations.
uint64_t pack_hit(float depth, vec3 q, vec3 d, vec3 inv_radii, float ray_len2, vec3 color,
                  uint index, vec4 light_local) {
#ifdef DEBUG_OUTPUTS
    uint low = index + 1u;
#else
    vec3 n = q * inv_radii;
    float n2 = dot(n, n);
    float cos_nv = max(abs(dot(q, d)) / sqrt(n2 * ray_len2), 0.0);
    vec3 c = shade_cos(color, cos_nv);
#ifdef EFFECT_MAPS
    float f = pipeline_effect_factor(maps, map_resolution, index, q, n * inversesqrt(n2),
                                     light_local);
    c = distinct_from_background(c * f);
#endif
    uint low = packUnorm4x8(vec4(c, 1.0));
#endif
    return (uint64_t(floatBitsToUint(depth)) << 32) | uint64_t(low);
}

// One glyph's rectangle of pixels and what its pixel tests need, set up by one invocation and
// handed to the others of its subgroup. area = 0: nothing to splat (off screen, on the raster
// list, past the last glyph, or thin: those an invocation tests itself).
struct SplatJob {
    uint area;     // pixels in the rectangle
    uint width;    // its width
    uint first;    // its first pixel: x | y << 16
    uint index;    // the glyph
    uint color;    // RGBA8
    vec3 o;        // the eye in the glyph's unit-sphere frame
    vec3 u0;       // the ray through NDC (x, y) in that frame is u0 + x·ux + y·uy
    vec3 ux;       // (orthographic: its direction is u0, its origin o + x·ux + y·uy)
    vec3 uy;
    vec3 inv_radii;
    vec4 light_local;  // the light in the glyph's frame, w: k (EFFECT_SHADOWS; else unused)
};

// Appends the glyph to the raster half's list.
void to_raster(uint index) {
    RasterList raster = push.p.raster;
    uint slot = atomicAdd(raster.instance_count, 1u);
    raster.list[slot] = index;
}

// Glyphs so thin seen from the eye that o + s·d cancels in f32 (GlyphRays.thin): this
// invocation tests each pixel of the rectangle from the glyph's box face itself.
void splat_thin(GlyphRays rays, Glyph g, uint index, SplatView view, ivec2 first, uvec2 size,
                vec4 light_local) {
    Visibility vis = push.p.vis;
    uint width = push.p.size_count.x;
    for (uint y = 0u; y < size.y; ++y) {
        for (uint x = 0u; x < size.x; ++x) {
            uvec2 px = uvec2(first) + uvec2(x, y);
            vec3 q;
            uint steps;
            vec3 dir = pixel_ray(view, px);
            vec3 e = ORTHOGRAPHIC == 1u ? rays.e + rays.Rt * (pixel_origin(view, px) - view.eye)
                                        : rays.e;
            float s = thin_glyph_hit(rays, e, dir, q, steps);
            if (s < view.near) continue;
            float depth = splat_depth(view, s);
            uint64_t packed = pack_hit(depth, q, rays.to_unit * dir, 1.0 / g.radii,
                                       dot(dir, dir), g.color, index, light_local);
            atomicMax(vis.px[px.y * width + px.x], packed);
#ifdef EFFECT_AA
            atomicMax(aa_vis.px[px.y * width + px.x], aa_word(depth, index));
#endif
        }
    }
}

SplatJob set_up(uint index, SplatView view) {
    SplatJob job;
    job.area = 0u;
    uvec4 size_count = push.p.size_count;
    if (index >= size_count.z) return job;
    vec4 row0 = push.p.row0, row1 = push.p.row1, row3 = push.p.row3;
    Glyph g = load_glyph(push.p.instances, index);
    vec3 eye = view.eye;
    float near = view.near;
    vec3 f = view.ray0;

    // Depth range of the glyph along the view direction: half extent |Λ Rᵀ f|.
    float z = dot(g.center - eye, f);
    float extent = length(g.radii * (transpose(g.R) * f));
    if (z + extent < near) return job;  // wholly behind the near plane
    if (z - extent <= near * 1.001) {
        // The near plane cuts it (or the eye is inside): the box proxies handle that exactly.
        to_raster(index);
        return job;
    }

    // Bounds of the projected quadric: with T = VP·M (M: unit sphere → glyph) and
    // D = diag(1, 1, 1, −1), x± = (⟨r1,r4⟩ ± √(⟨r1,r4⟩² − ⟨r4,r4⟩⟨r1,r1⟩)) / ⟨r4,r4⟩ in NDC.
    mat4 M = mat4(vec4(g.R[0] * g.radii.x, 0.0), vec4(g.R[1] * g.radii.y, 0.0),
                  vec4(g.R[2] * g.radii.z, 0.0), vec4(g.center, 1.0));
    // Rows of T (row · M); in f32 they are the geometry to f32 precision, but the
    // discriminant is a small difference of large products for thin glyphs seen end-on, so it
    // is formed in f64.
    // (Orthographic: row 3 is (0, 0, 0, 1); the formula holds for any projective matrix.)
    vec4 row_w = ORTHOGRAPHIC == 1u ? vec4(0.0, 0.0, 0.0, 1.0) : row3;
    dvec4 r1 = dvec4(row0 * M), r2 = dvec4(row1 * M), r4 = dvec4(row_w * M);
    const dvec4 Dm = dvec4(1.0, 1.0, 1.0, -1.0);
    double a = dot(r4 * Dm, r4);
    double bx = dot(r1 * Dm, r4), cx = dot(r1 * Dm, r1);
    double by = dot(r2 * Dm, r4), cy = dot(r2 * Dm, r2);
    double dx = bx * bx - a * cx, dy = by * by - a * cy;
    if (!(a < 0.0lf && dx >= 0.0lf && dy >= 0.0lf)) {
        // Not a bounded ellipse on screen (cannot happen in front of the eye, but rounding at
        // the extremes): the box proxies decide.
        to_raster(index);
        return job;
    }
    double hx = sqrt(dx), hy = sqrt(dy);
    // a < 0, so (b + h)/a is the smaller root.
    vec2 lo = vec2(dvec2(bx + hx, by + hy) / a);
    vec2 hi = vec2(dvec2(bx - hx, by - hy) / a);
    vec2 size = view.size;
    // Pixel centres (i + 0.5)·2/W − 1 within [lo, hi] (bounds exact to f64 rounding; a
    // thousandth of a pixel of slack).
    ivec2 first = ivec2(ceil((lo + 1.0) * 0.5 * size - 0.5 - 1e-3));
    ivec2 last = ivec2(floor((hi + 1.0) * 0.5 * size - 0.5 + 1e-3));
    first = max(first, ivec2(0));
    last = min(last, ivec2(size) - 1);
    if (any(greaterThan(first, last))) return job;  // off screen
    uvec2 extent_px = uvec2(last - first + 1);
    uint area = extent_px.x * extent_px.y;
    if (area > size_count.w) {
        to_raster(index);
        return job;
    }

    // The resolve shades only the tiles some splatted rectangle reaches.
    {
        Tiles tiles = push.p.tiles;
        uint tiles_per_row = (size_count.x + TILE - 1u) / TILE;
        uvec2 t0 = uvec2(first) / TILE, t1 = uvec2(last) / TILE;
        for (uint ty = t0.y; ty <= t1.y; ++ty) {
            for (uint tx = t0.x; tx <= t1.x; ++tx) tiles.t[ty * tiles_per_row + tx] = 1u;
        }
    }

    GlyphRays rays = glyph_rays(g, eye);
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(maps);
    vec4 light_local = vec4(rays.Rt * light.xyz, light.w);
#else
    vec4 light_local = vec4(0.0);
#endif
    if (rays.thin) {
        splat_thin(rays, g, index, view, first, extent_px, light_local);
        return job;
    }
    job.light_local = light_local;
    job.area = area;
    job.width = extent_px.x;
    job.first = uint(first.x) | (uint(first.y) << 16);
    job.index = index;
    job.color = packUnorm4x8(vec4(g.color, 1.0));
    job.o = rays.o;
    job.u0 = rays.to_unit * view.ray0;
    job.ux = rays.to_unit * view.ray_dx;
    job.uy = rays.to_unit * view.ray_dy;
    job.inv_radii = 1.0 / g.radii;
    return job;
}

// Pixel i of a rectangle `w` wide, rows first: (i mod w, i div w), the quotient from a float
// reciprocal (off by at most one for i < 2^24), corrected exactly.
uvec2 rect_pixel(uint i, uint w, float inv_w) {
    uint ry = uint(float(i) * inv_w);
    if (ry * w > i) ry -= 1u;
    if ((ry + 1u) * w <= i) ry += 1u;
    return uvec2(i - ry * w, ry);
}

// One glyph's rectangle, shared by the subgroup's lanes (every argument subgroup-uniform).
void splat_rectangle(SplatJob job, SplatView view) {
    Visibility vis = push.p.vis;
    uint width = push.p.size_count.x;
    vec2 half_size = 0.5 * view.size;
    uint lane = gl_SubgroupInvocationID, lanes = gl_SubgroupSize;
    uvec2 first = uvec2(job.first & 0xFFFFu, job.first >> 16);
    vec3 color = unpackUnorm4x8(job.color).rgb;
    float inv_w = 1.0 / float(job.width);
    // The lanes take the rectangle's pixels in turn. (For the march, lanes that each kept
    // marching pixels of their own, refilled by subgroup ballots when half were done, cost
    // 1.4–2.2× the instructions on lavapipe: its ballots and the masked refill code outweigh
    // the steps they save.)
    for (uint i = lane; i < job.area; i += lanes) {
        uvec2 px = first + rect_pixel(i, job.width, inv_w);
        vec2 ndc = (vec2(px) + 0.5) / half_size - 1.0;
        vec3 o = ORTHOGRAPHIC == 1u ? job.o + ndc.x * job.ux + ndc.y * job.uy : job.o;
        vec3 d = ORTHOGRAPHIC == 1u ? job.u0 : job.u0 + ndc.x * job.ux + ndc.y * job.uy;
        float s = unit_sphere_hit(o, d);
        if (s < view.near) continue;
        vec3 dir = ORTHOGRAPHIC == 1u ? view.ray0
                                      : view.ray0 + ndc.x * view.ray_dx + ndc.y * view.ray_dy;
        float depth = splat_depth(view, s);
        uint64_t packed = pack_hit(depth, o + s * d, d, job.inv_radii, dot(dir, dir), color,
                                   job.index, job.light_local);
        atomicMax(vis.px[px.y * width + px.x], packed);
#ifdef EFFECT_AA
        atomicMax(aa_vis.px[px.y * width + px.x], aa_word(depth, job.index));
#endif
    }
}

void main() {
    uvec4 size_count = push.p.size_count;
    frame.background = push.p.background;
#ifdef EFFECT_MAPS
    maps = EffectMaps(packUint2x32(push.p.raster.effect_maps));
    map_resolution = floatBitsToUint(push.p.background.w) & 0xFFu;  // frame.glsl's low byte
#endif
#ifdef EFFECT_AA
    aa_vis = AaVisibility(packUint2x32(push.p.raster.aa_words));
#endif
    SplatView view = splat_view_rows(push.p.row0, push.p.row1, push.p.row3, push.p.eye_near,
                                     size_count.xy);
    uint index = LINEAR_GROUP * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    // Every invocation stays to the end (no early return): the subgroup operations below need
    // the whole subgroup.
    SplatJob mine = set_up(index, view);
    for (uint k = 0u; k < gl_SubgroupSize; ++k) {
        SplatJob job;
        job.area = subgroupShuffle(mine.area, k);
        if (job.area == 0u) continue;
        job.width = subgroupShuffle(mine.width, k);
        job.first = subgroupShuffle(mine.first, k);
        job.index = subgroupShuffle(mine.index, k);
        job.color = subgroupShuffle(mine.color, k);
        job.o = subgroupShuffle(mine.o, k);
        job.u0 = subgroupShuffle(mine.u0, k);
        job.ux = subgroupShuffle(mine.ux, k);
        job.uy = subgroupShuffle(mine.uy, k);
        job.inv_radii = subgroupShuffle(mine.inv_radii, k);
#ifdef EFFECT_SHADOWS
        job.light_local = subgroupShuffle(mine.light_local, k);
#else
        job.light_local = vec4(0.0);
#endif
        splat_rectangle(job, view);
    }
}

#version 450
// The compute visibility path: one invocation per glyph projects its silhouette's bounding
// rectangle (the exact bounds of the projected quadric, Sigg et al. 2006), tests every pixel
// centre inside it exactly (ray ∩ ellipsoid, or the paper's march with SPLAT_MARCH_SDF) and
// keeps the nearest hit per pixel with a 64-bit atomicMax of (reversed-Z depth ‖ glyph + 1) in
// a visibility buffer (Schütz et al. 2021). Nothing is shaded here: the resolve pass shades
// each covered pixel once. Glyphs whose rectangle is large, or that reach the near plane (the
// eye inside or beside them), go to the raster list instead: box proxies drawn in the same
// frame, depth-tested against the resolved depth.
#extension GL_EXT_shader_atomic_int64 : require
#extension GL_ARB_gpu_shader_fp64 : enable
#include "common/glyph.glsl"
#include "common/splat.glsl"

layout(local_size_x = 64) in;

// shading.glsl reads the background from `frame` (push constants in the graphics shaders).
struct SplatFrame {
    vec4 background;
};
SplatFrame frame;
#include "common/shading.glsl"

// What the visibility buffer keeps for a hit: depth in the high word; in the low word the
// pixel's shaded colour (RGBA8: the nearest hit's colour wins with its depth, so the resolve
// fetches no glyph record), or with DEBUG_OUTPUTS the glyph index + 1 (the resolve then
// recomputes normal and steps for the debug attachment).
uint64_t pack_hit(float depth, vec3 q, vec3 d, Glyph g, uint index) {
#ifdef DEBUG_OUTPUTS
    uint low = index + 1u;
#else
    vec3 n = q / g.radii;                 // glyph-frame normal ∝ Λ⁻¹ q
    vec3 view_dir = normalize(d * g.radii);  // the ray in the glyph frame
    uint low = packUnorm4x8(vec4(shade(g.color, normalize(n), -view_dir), 1.0));
#endif
    return (uint64_t(floatBitsToUint(depth)) << 32) | uint64_t(low);
}

layout(push_constant) uniform Push {
    SplatParams p;
} push;

void main() {
    SplatParams p = push.p;
    frame.background = p.background;
    // Every parameter is loaded whole into a local first: lavapipe 22.3 returned wrong values
    // for some single-component reads through the buffer reference (p.forward.z).
    uvec4 size_count = p.size_count;
    mat4 view_proj = p.view_proj;
    uint index = gl_GlobalInvocationID.x;
    if (index >= size_count.z) return;
    Glyph g = load_glyph(p.instances, index);
    SplatView view = splat_view(view_proj, p.eye_near, size_count.xy);
    vec4 forward = p.forward;
    vec3 eye = view.eye;
    float near = view.near;
    vec3 f = forward.xyz;

    // Depth range of the glyph along the view direction: half extent |Λ Rᵀ f|.
    float z = dot(g.center - eye, f);
    float extent = length(g.radii * (transpose(g.R) * f));
    if (z + extent < near) return;  // wholly behind the near plane
    if (z - extent <= near * 1.001) {
        // The near plane cuts it (or the eye is inside): the box proxies handle that exactly.
        uint slot = atomicAdd(p.raster.instance_count, 1u);
        p.raster.list[slot] = index;
        return;
    }

    // Bounds of the projected quadric: with T = VP·M (M: unit sphere → glyph) and
    // D = diag(1, 1, 1, −1), x± = (⟨r1,r4⟩ ± √(⟨r1,r4⟩² − ⟨r4,r4⟩⟨r1,r1⟩)) / ⟨r4,r4⟩ in NDC.
    mat4 M = mat4(vec4(g.R[0] * g.radii.x, 0.0), vec4(g.R[1] * g.radii.y, 0.0),
                  vec4(g.R[2] * g.radii.z, 0.0), vec4(g.center, 1.0));
    mat4 T = transpose(view_proj * M);  // columns of T's transpose are T's rows
    // The rows in f32 are the geometry to f32 precision; the discriminant is a small
    // difference of large products for thin glyphs seen end-on, so it is formed in f64.
    dvec4 r1 = dvec4(T[0]), r2 = dvec4(T[1]), r4 = dvec4(T[3]);
    const dvec4 Dm = dvec4(1.0, 1.0, 1.0, -1.0);
    double a = dot(r4 * Dm, r4);
    double bx = dot(r1 * Dm, r4), cx = dot(r1 * Dm, r1);
    double by = dot(r2 * Dm, r4), cy = dot(r2 * Dm, r2);
    double dx = bx * bx - a * cx, dy = by * by - a * cy;
    if (!(a < 0.0lf && dx >= 0.0lf && dy >= 0.0lf)) {
        // Not a bounded ellipse on screen (cannot happen in front of the eye, but rounding at
        // the extremes): the box proxies decide.
        uint slot = atomicAdd(p.raster.instance_count, 1u);
        p.raster.list[slot] = index;
        return;
    }
    double hx = sqrt(dx), hy = sqrt(dy);
    // a < 0, so (b + h)/a is the smaller root.
    vec2 lo = vec2(dvec2(bx + hx, by + hy) / a);
    vec2 hi = vec2(dvec2(bx - hx, by - hy) / a);
    vec2 size = vec2(size_count.xy);
    // Pixel centres (i + 0.5)·2/W − 1 within [lo, hi] (bounds exact to f64 rounding; a
    // thousandth of a pixel of slack).
    ivec2 first = ivec2(ceil((lo + 1.0) * 0.5 * size - 0.5 - 1e-3));
    ivec2 last = ivec2(floor((hi + 1.0) * 0.5 * size - 0.5 + 1e-3));
    first = max(first, ivec2(0));
    last = min(last, ivec2(size) - 1);
    if (any(greaterThan(first, last))) return;  // off screen
    uvec2 extent_px = uvec2(last - first + 1);
    if (extent_px.x * extent_px.y > size_count.w) {
        uint slot = atomicAdd(p.raster.instance_count, 1u);
        p.raster.list[slot] = index;
        return;
    }

    // The resolve shades only the tiles some splatted rectangle reaches.
    {
        Tiles tiles = p.tiles;
        uint tiles_per_row = (size_count.x + TILE - 1u) / TILE;
        uvec2 t0 = uvec2(first) / TILE, t1 = uvec2(last) / TILE;
        for (uint ty = t0.y; ty <= t1.y; ++ty) {
            for (uint tx = t0.x; tx <= t1.x; ++tx) tiles.t[ty * tiles_per_row + tx] = 1u;
        }
    }

    GlyphRays rays = glyph_rays(g, eye);
    Visibility vis = p.vis;
    uint width = size_count.x;
    // Along a row the ray is d(x) = A + x·B in the unit-sphere frame (x: NDC). It hits where
    // |o × d|² ≤ |d|², a quadratic in x: qa·x² + 2·qb·x + qc ≤ 0, so each row tests only the
    // pixels of its exact span (in f64: the coefficients are differences of near-equal terms
    // for thin or distant glyphs), and the per-pixel test below decides each pixel as the
    // resolve pass will.
    vec3 B = rays.to_unit * view.ray_dx;
    dvec3 o64 = dvec3(rays.o), B64 = dvec3(B);
    dvec3 w = cross(o64, B64);
    double qa = dot(w, w) - dot(B64, B64);
    vec2 half_size = 0.5 * size;
    for (int y = first.y; y <= last.y; ++y) {
        float ny = (float(y) + 0.5) / half_size.y - 1.0;
        vec3 A = rays.to_unit * (view.ray0 + ny * view.ray_dy);
        dvec3 A64 = dvec3(A);
        dvec3 u = cross(o64, A64);
        double qb = dot(u, w) - dot(A64, B64);
        double qc = dot(u, u) - dot(A64, A64);
        double disc = qb * qb - qa * qc;
        int x0 = first.x, x1 = last.x;
        if (rays.thin) {
            // No span: its coefficients cancel even in f64 here. Each pixel of the row is
            // tested from the glyph's box face.
            for (int x = x0; x <= x1; ++x) {
                vec3 q;
                uint steps;
                vec3 dir = pixel_ray(view, uvec2(x, y));
                float s = thin_glyph_hit(rays, dir, q, steps);
                if (s < near) continue;
                uint64_t packed = pack_hit(near / s, q, rays.to_unit * dir, g, index);
                atomicMax(vis.px[uint(y) * width + uint(x)], packed);
            }
            continue;
        }
        if (qa > 0.0lf) {
            if (disc < 0.0lf) continue;
            double h = sqrt(disc);
            vec2 span = vec2(dvec2(-qb - h, -qb + h) / qa);
            x0 = max(x0, int(ceil((span.x + 1.0) * half_size.x - 0.5 - 1e-3)));
            x1 = min(x1, int(floor((span.y + 1.0) * half_size.x - 0.5 + 1e-3)));
        }
        for (int x = x0; x <= x1; ++x) {
            float nx = (float(x) + 0.5) / half_size.x - 1.0;
            vec3 d = A + nx * B;
            float s = unit_sphere_hit(rays.o, d);
            if (s < near) continue;
            uint64_t packed = pack_hit(near / s, rays.o + s * d, d, g, index);
            atomicMax(vis.px[uint(y) * width + uint(x)], packed);
        }
    }
}

#version 450
// Sphere tracing of the ellipsoid SDF inside its box proxy (the paper's method).
//
// In the glyph frame the ellipsoid is the unit sphere under Λ = diag(radii): its SDF is
// f(p) = |Λ⁻¹p| − 1, exact in the unit-sphere space and not a distance in world units.
// Two bounds turn it into a safe world-space step:
//   BOUND 0, "directional": along this ray |Λ⁻¹p| changes at most at rate k = |Λ⁻¹d|, so a step
//            of f/k never overshoots; it is exact sphere tracing of the unit sphere.
//   BOUND 1, "lipschitz": the paper's f·min(radii), valid in every direction; thin glyphs then
//            take very many steps.
//   BOUND 2, "segment": the bound of the segment ahead along this ray (segment tracing, Galin
//            et al. 2020): f is convex along every ray, so from outside the rate of change at
//            the current point bounds it up to the surface. Quadratic convergence where the
//            others crawl: a ray grazing the silhouette takes ~10 steps, not ~90.
#include "common/frame.glsl"
#include "common/shading.glsl"
#include "common/box_ray.glsl"
#ifdef AA_COVERAGE
#include "common/coverage.glsl"
#endif

layout(constant_id = 0) const uint MAX_STEPS = 96u;
layout(constant_id = 1) const float HIT_EPS = 1e-4;     // in units of the glyph's own size
layout(constant_id = 2) const uint NORMALS = 0u;        // 0 analytic gradient, 1 central diffs
layout(constant_id = 3) const uint BOUND = 0u;          // 0 directional, 1 lipschitz (paper), 2 segment
layout(constant_id = 4) const uint REFINE = 1u;         // 1: one Newton step after the hit
layout(constant_id = 5) const uint EARLY_MISS = 1u;     // 1: stop at the ray's closest approach
// Level of detail: glyphs whose largest radius is under LOD_PX pixels on screen march with
// LOD_STEPS and LOD_EPS instead (0 turns it off).
layout(constant_id = 6) const float LOD_PX = 0.0;
layout(constant_id = 7) const uint LOD_STEPS = 16u;
layout(constant_id = 8) const float LOD_EPS = 1e-2;

layout(location = 10) flat in float v_size_px;

layout(location = 0) out vec4 out_color;

float sdf_unit(vec3 p, vec3 inv_r) {
    return length(p * inv_r) - 1.0;
}

void main() {
#ifdef AA_COVERAGE
    // Antialiasing by coverage (common/coverage.glsl). In boxes only the pixels the glyph
    // covers wholly are drawn here, its edge pixels by the edge pass; quads draw both.
#ifdef AA_ONE_PASS
    // In quads: edge pixels (partly covered) are shaded at their covered part's centroid, at
    // alpha = coverage: the ray through it (the pixel's, shifted on the quad's plane, the
    // centre's) meets the glyph where its closest approach says (in closed form, not
    // marched). Inside pixels are marched as without antialiasing.
    PixelSilhouette sil = pixel_silhouette();
    vec2 cover = pixel_coverage(sil);
    bool edge = v_whole == 0u && !pixel_inside(sil, 0.0);
    if (edge && !(cover.x > 0.0)) discard;
    vec2 offset = edge ? cover.y * sil.normal : vec2(0.0);
    BoxRay ray = box_ray_through(offset.x * v_pixel_dx + offset.y * v_pixel_dy, edge);
#else
    if (v_whole == 0u && !pixel_inside(pixel_silhouette(), 0.0)) discard;
#endif
#endif
#ifndef AA_ONE_PASS
    const bool edge = false;
    BoxRay ray = box_ray();
#endif
    vec3 dir = ray.dir;
    vec3 inv_r = 1.0 / v_radii;
    float k = length(dir * inv_r);
    float inv_k = 1.0 / k;
    float r_min = min(min(v_radii.x, v_radii.y), v_radii.z);

    // The march ends where the ray is nearest the glyph's centre in the unit-sphere frame: a
    // convex glyph is entered before that point or not at all. If even that point is outside,
    // the ray misses (EARLY_MISS), without marching. Without this, rays that pass close to the
    // silhouette take many ever-shorter steps, and on SIMD hardware a whole block waits for them.
    vec3 o = ray.start * inv_r;
    vec3 d = dir * inv_r;
    float s_closest = max(-dot(o, d) * inv_k * inv_k, 0.0);
    vec3 closest = o + s_closest * d;
    float t_end;
    if (EARLY_MISS == 1u && v_inside == 0u) {
        if (dot(closest, closest) > (1.0 + HIT_EPS) * (1.0 + HIT_EPS) && !edge) discard;
        t_end = ray.t_start + s_closest + 2.0 * HIT_EPS * inv_k;
    } else {
        t_end = box_exit(ray);
    }

    // Folded away when LOD_PX is 0 (specialisation), so the default march keeps a constant
    // loop bound.
    bool coarse = LOD_PX > 0.0 && v_size_px < LOD_PX;
    uint max_steps = coarse ? LOD_STEPS : MAX_STEPS;
    float hit_eps = coarse ? LOD_EPS : HIT_EPS;
    // The march runs in the unit-sphere frame (q = Λ⁻¹p), where f is |q| − 1: no per-step
    // scaling, and the step's division by k is a multiplication (sqrt and divide are the slow
    // instructions of a CPU rasterizer's step).
    float t = ray.t_start;
    vec3 q = o;
#ifdef QUAD_PROXY
    // In a quad nothing ties the march to the box: it starts where the ray enters the glyph's
    // bounding ellipsoid, the glyph scaled by BOX_MARGIN (inside the box; fewer steps). The
    // box proxy keeps the paper's start on its face.
    if (v_inside == 0u) {
        float to_bound = max(BOX_MARGIN * BOX_MARGIN - dot(closest, closest), 0.0);
        float s_bound = max(s_closest - sqrt(to_bound) * inv_k, 0.0);
        t += s_bound;
        q += s_bound * d;
    }
#endif
    bool hit = false;
    uint steps = 0u;
    for (uint i = 0u; i < max_steps; ++i) {
        float f = length(q) - 1.0;
        steps = i + 1u;
        if (abs(f) < hit_eps || edge) {
            hit = true;
            break;
        }
        // abs(): from inside the glyph (eye within it) march forward to the exit surface.
        float step_len;
        if (BOUND == 2u) {
            // Local bound: |q(t)| is convex in t, so ahead of the ray's closest approach its
            // rate of change only falls; from outside, the rate here bounds the rest of the
            // way to the surface (a Newton step, which cannot pass it). Inside, where the rate
            // grows towards the exit, the directional bound k.
            float rate = -dot(q, d) / (f + 1.0);
            step_len = f > 0.0 ? f / max(rate, 1e-7 * k) : -f * inv_k;
        } else {
            step_len = BOUND == 0u ? abs(f) * inv_k : abs(f) * r_min;
        }
        t += step_len;
        if (t > t_end) break;
        q += step_len * d;
    }
    if (!hit) discard;

    // Sphere tracing stops up to HIT_EPS short of the surface, which at grazing angles is a long
    // way along the ray. One Newton step on f along the ray removes most of that: |q(t)| is
    // convex in t, so from outside the step cannot pass the surface.
    if (REFINE == 1u && !edge) {
        float q_len = length(q);
        float slope = dot(q, d) / q_len;   // d f / d t
        float f = q_len - 1.0;
        if (abs(slope) > 1e-6 * k) {
            float dt = clamp(-f / slope, -4.0 * HIT_EPS * inv_k, 4.0 * HIT_EPS * inv_k);
            t += dt;
            q += dt * d;
        }
    }
    vec3 view_dir = -dir;
#ifdef AA_ONE_PASS
    // The centroid ray's entry, or where it passes just outside its closest approach.
    vec3 q_edge = closest - sqrt(max(1.0 - dot(closest, closest), 0.0)) * inv_k * d;
    q = edge ? q_edge / max(length(q_edge), 1.0) : q;
#endif
    vec3 p = q * v_radii;

    vec3 n;
    if (NORMALS == 0u) {
        n = q * inv_r;  // ∇|Λ⁻¹p| ∝ Λ⁻²p = Λ⁻¹q
    } else {
        float h = 1e-3 * r_min;
        n = vec3(
            sdf_unit(p + vec3(h, 0, 0), inv_r) - sdf_unit(p - vec3(h, 0, 0), inv_r),
            sdf_unit(p + vec3(0, h, 0), inv_r) - sdf_unit(p - vec3(0, h, 0), inv_r),
            sdf_unit(p + vec3(0, 0, h), inv_r) - sdf_unit(p - vec3(0, 0, h), inv_r));
    }
    // Lighting needs only angles, which the glyph frame's rotation preserves.
    vec3 color = shade(v_color, normalize(n), view_dir);
#ifdef EFFECT_MAPS
    color = apply_effects(color, v_glyph, q, normalize(n));
#endif
#ifdef AA_ONE_PASS
    float alpha = edge ? clamp(cover.x, 0.0, 1.0) : 1.0;
    out_color = vec4(color * alpha, alpha);  // premultiplied (vk::pipeline's blending)
    float depth = edge ? local_point_depth(p) : ray_depth(ray, t);
#else
    out_color = vec4(color, 1.0);
    float depth = ray_depth(ray, t);
#endif
    gl_FragDepth = depth;
#ifdef EFFECT_AA
    aa_record(depth);
#endif
#ifdef DEBUG_OUTPUTS
    out_debug = edge ? vec4(0.0) : debug_output(normalize(v_to_world * n), float(steps), max(max(v_radii.x, v_radii.y), v_radii.z));
#endif
}

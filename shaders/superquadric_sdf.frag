#version 450
// Superquadric tensor glyphs (Kindlmann 2004; Teem's ten/glyph.c), sphere-traced inside the
// ellipsoid box proxies and from the same 32-byte records: the shape comes from the radii
// (taken as eigenvalues, sorted: local x = e1, z = e3).
//   cl = (λ1 − λ2)/Σλ, cp = 2(λ2 − λ3)/Σλ, edge sharpness γ;
//   cl ≥ cp: α = (1 − cp)^γ, β = (1 − cl)^γ, about x: h = ((|y|^(2/α) + |z|^(2/α))^(α/β) + |x|^(2/β))^(β/2)
//   cp > cl: α = (1 − cl)^γ, β = (1 − cp)^γ, about z: h = ((|x|^(2/α) + |y|^(2/α))^(α/β) + |z|^(2/β))^(β/2)
// in the unit frame q = Λ⁻¹p; the surface is h = 1.
//
// Why the march is safe: h is a composition of q-norms with q = 2/α, 2/β ≥ 2, each of
// gradient norm ≤ 1, so |∇h| ≤ 1 and h − 1 never exceeds the distance to the surface in the
// unit frame; along the ray q moves at rate k = |Λ⁻¹d|, so a step of (h − 1)/k never overshoots
// (the ellipsoid's directional bound, of which this is the α = β = 1 case). h is homogeneous of
// degree 1, so it is evaluated on q / max|q_i| (components ≤ 1: no overflow for sharp edges).
#include "common/frame.glsl"
#include "common/shading.glsl"
#include "common/box_ray.glsl"

layout(constant_id = 0) const uint MAX_STEPS = 512u;
layout(constant_id = 1) const float HIT_EPS = 1e-4;
layout(constant_id = 2) const float GAMMA = 3.0;

layout(location = 0) out vec4 out_color;

float pw(float x, float e) {
    return x <= 0.0 ? 0.0 : exp2(log2(x) * e);
}

float superquadric(vec3 q, vec2 ab, bool about_x) {
    vec3 a = abs(q);
    float m = max(max(a.x, a.y), a.z);
    if (m <= 0.0) return 0.0;
    a /= m;
    vec3 s = about_x ? a.yzx : a.xyz;  // s.z is the axis of revolution
    float r = pw(pw(s.x, 2.0 / ab.x) + pw(s.y, 2.0 / ab.x), ab.x / ab.y);
    return m * pw(r + pw(s.z, 2.0 / ab.y), ab.y / 2.0);
}

void main() {
    BoxRay ray = box_ray();
    vec3 dir = ray.dir;
    vec3 inv_r = 1.0 / v_radii;
    float k = length(dir * inv_r);
    float sum = v_radii.x + v_radii.y + v_radii.z;
    float cl = (v_radii.x - v_radii.y) / sum;
    float cp = 2.0 * (v_radii.y - v_radii.z) / sum;
    bool about_x = cl >= cp;
    // Exponents below 0.02 (edges sharper than a 100-norm) change nothing visible.
    vec2 ab = about_x ? vec2(pow(1.0 - cp, GAMMA), pow(1.0 - cl, GAMMA))
                      : vec2(pow(1.0 - cl, GAMMA), pow(1.0 - cp, GAMMA));
    ab = clamp(ab, 0.02, 1.0);

    float t = ray.t_start;
    float t_end = box_exit(ray);
    vec3 p = ray.start;
    bool hit = false;
    uint steps = 0u;
    for (uint i = 0u; i < MAX_STEPS; ++i) {
        float f = superquadric(p * inv_r, ab, about_x) - 1.0;
        steps = i + 1u;
        if (abs(f) < HIT_EPS) {
            hit = true;
            break;
        }
        float step_len = abs(f) / k;
        t += step_len;
        if (t > t_end) break;
        p += step_len * dir;
    }
    if (!hit) discard;
    float h = 1e-3 * min(min(v_radii.x, v_radii.y), v_radii.z);
    vec3 n = vec3(
        superquadric((p + vec3(h, 0, 0)) * inv_r, ab, about_x) - superquadric((p - vec3(h, 0, 0)) * inv_r, ab, about_x),
        superquadric((p + vec3(0, h, 0)) * inv_r, ab, about_x) - superquadric((p - vec3(0, h, 0)) * inv_r, ab, about_x),
        superquadric((p + vec3(0, 0, h)) * inv_r, ab, about_x) - superquadric((p - vec3(0, 0, h)) * inv_r, ab, about_x));
    n = length(n) > 0.0 ? normalize(n) : -dir;
    out_color = vec4(shade(v_color, n, -dir), 1.0);
    gl_FragDepth = ray_depth(ray, t);
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(v_to_world * n), float(steps), max(max(v_radii.x, v_radii.y), v_radii.z));
#endif
}

#version 450
// Sphere tracing of the paper's uncertainty cone: d(p) = max(f_C(p), f_B(p)) with
// f_C(p) = |(x, z)| cos θ − |y| sin θ (double cone about local y) and
// f_B(p) = |max(|p| − s, 0)| (outside distance of the clipping box).
//
// f_C is not the distance to the cone: it is the distance to the full line through the apex
// in the (|(x,z)|, |y|) half-plane, never more than the distance to the cone's half-line, so
// it is a lower bound; max() of lower bounds of two sets bounds the distance to their
// intersection from below. Steps of d therefore never overshoot (no holes) for any θ.
#include "common/frame.glsl"
#include "common/shading.glsl"
#include "common/box_ray.glsl"

// Defaults only: the engine always sets these (render/mod.rs, CONE_SHADER).
layout(constant_id = 0) const uint MAX_STEPS = 160u;
layout(constant_id = 1) const float HIT_EPS = 1e-4;   // in units of min(s, s·tan θ)

layout(location = 9) flat in vec2 v_cone;  // cos θ, sin θ
#ifdef EFFECT_MAPS
layout(location = 13) flat in uint v_map;  // its effect map (common/effects.glsl)
#endif

layout(location = 0) out vec4 out_color;

float sdf_cone(vec3 p, float s) {
    float fc = length(p.xz) * v_cone.x - abs(p.y) * v_cone.y;
    float fb = length(max(abs(p) - vec3(s), 0.0));
    return max(fc, fb);
}

void main() {
    BoxRay ray = box_ray();
    float s = v_radii.x;
    // The epsilon scales with the cone's own width (s·tan θ for narrow cones): relative to s
    // alone, a 0.1° cone would be drawn ~7 % too wide.
    float eps = HIT_EPS * s * min(1.0, v_cone.y / v_cone.x);
    float t_end = box_exit(ray);
    float t = ray.t_start;
    vec3 p = ray.start;
    bool hit = false;
    uint steps = 0u;
    for (uint i = 0u; i < MAX_STEPS; ++i) {
        float d = sdf_cone(p, s);
        steps = i + 1u;
        if (abs(d) < eps) {
            hit = true;
            break;
        }
        // abs(): from inside the solid (eye within it) march forward to its exit surface.
        float step_len = abs(d);
        t += step_len;
        if (t > t_end) break;
        p += step_len * ray.dir;
    }
    if (!hit) discard;
    // Normal by central differences: the cone's gradient jumps at the rim and the apex.
    float h = 1e-3 * s;
    vec3 n = vec3(
        sdf_cone(p + vec3(h, 0, 0), s) - sdf_cone(p - vec3(h, 0, 0), s),
        sdf_cone(p + vec3(0, h, 0), s) - sdf_cone(p - vec3(0, h, 0), s),
        sdf_cone(p + vec3(0, 0, h), s) - sdf_cone(p - vec3(0, 0, h), s));
    n = length(n) > 0.0 ? normalize(n) : -ray.dir;
    vec3 color = shade(v_color, n, -ray.dir);
#ifdef EFFECT_MAPS
    // Ambient occlusion and shadows from the cone's map at the hit (effects.glsl: cone maps),
    // except where the march starts, inside a box the near plane cuts: the solid's face cut by
    // the near plane (the eye inside the cone), no surface of it, drawn without effects.
    bool cut = steps == 1u && v_inside == 1u;
    if (!cut) {
#ifdef EFFECT_SHADOWS
        vec4 light = v_light_local;
#else
        vec4 light = vec4(0.0);
#endif
        float f = pipeline_effect_factor_at(frame_effect_maps(), effect_map_resolution(),
                                            v_map, cone_map_coords(p, s, v_cone), n, light);
        color = distinct_from_background(color * f);
    }
#endif
    out_color = vec4(color, 1.0);
    float depth = ray_depth(ray, t);
    gl_FragDepth = depth;
#ifdef EFFECT_AA
    aa_record(depth);
#endif
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(v_to_world * n), float(steps), s);
#endif
}

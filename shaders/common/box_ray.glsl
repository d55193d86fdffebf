// The view ray of one box-proxy fragment, in the glyph frame (rotated and centred, unscaled).
// Shared by the fragment shaders that draw inside box proxies (ellipsoid_box.vert feeds them)
// or inside screen-space quads (ellipsoid_quad.vert, with QUAD_PROXY defined).

layout(location = 0) in vec3 v_local;            // point on the box face (quad: on its plane)
layout(location = 1) flat in vec3 v_eye_local;   // eye, glyph frame
layout(location = 2) flat in vec3 v_radii;
layout(location = 3) flat in vec3 v_color;
layout(location = 4) flat in vec3 v_forward_local; // view direction, glyph frame
layout(location = 5) flat in uint v_inside;      // 1: box mirrored / quad cut by the near plane
#ifdef GLYPH_INDEX
layout(location = 11) flat in uint v_glyph;      // the record's index: its effect map, its id
#endif
#ifdef EFFECT_SHADOWS
layout(location = 12) flat in vec4 v_light_local; // the light, glyph frame (w: penumbra k)
#endif
#ifdef DEBUG_OUTPUTS
layout(location = 6) flat in mat3 v_to_world;
layout(location = 1) out vec4 out_debug;         // see debug_output()
#endif

#include "common/config.glsl"

struct BoxRay {
    vec3 origin;    // where the ray starts: the eye, or (orthographic) its point on the eye's plane
    vec3 dir;       // unit direction, glyph frame
    vec3 start;     // where marching starts, glyph frame
    float t_start;  // distance from the origin to `start`
    float cos_view; // cos of the angle between the ray and the view direction
#ifdef QUAD_PROXY
    float t_exit;   // distance from the origin to where the ray leaves the box
#endif
};

// The fragment's ray through v_local: from the eye (perspective) or along the view direction
// from the eye's plane (orthographic, where cos_view is 1 and distances are view depths).
// Returns the distance from the origin to v_local.
float fragment_ray_through(inout BoxRay r, vec3 local) {
    vec3 to_frag = local - v_eye_local;
    if (ORTHOGRAPHIC == 1u) {
        r.dir = v_forward_local;
        float t_frag = dot(to_frag, r.dir);
        r.origin = local - t_frag * r.dir;
        r.cos_view = 1.0;
        return t_frag;
    }
    float t_frag = length(to_frag);
    r.origin = v_eye_local;
    r.dir = to_frag / t_frag;
    r.cos_view = dot(r.dir, v_forward_local);
    return t_frag;
}

float fragment_ray(inout BoxRay r) {
    return fragment_ray_through(r, v_local);
}

#ifdef QUAD_PROXY
// With the screen-space quad (ellipsoid_quad.vert) the fragment is a point on the quad's plane,
// near the glyph, not on the box: the ray's entry into and exit from the box are found here
// (slab test about that point, so precise however far the eye is), and a ray that misses the
// box is discarded before any glyph work. The start is moved up to the near plane where the
// near plane cuts the box (v_inside then says so).
// The ray through v_local + `shift` (on the quad's plane); `keep`: one that misses the box is
// returned, not discarded (antialiasing by coverage's edge pixels: common/coverage.glsl).
BoxRay box_ray_through(vec3 shift, bool keep) {
    BoxRay r;
    vec3 local = v_local + shift;
    float t_frag = fragment_ray_through(r, local);
    vec3 half_size = v_radii * BOX_MARGIN;
    vec3 inv = 1.0 / mix(r.dir, vec3(1e-30), equal(r.dir, vec3(0.0)));
    // Where the near plane cuts the glyph the eye is near it: measure from the eye, as the
    // mirrored box does; otherwise from the quad's plane point, near the glyph.
    vec3 from = v_inside == 1u ? r.origin : local;
    float t_from = v_inside == 1u ? 0.0 : t_frag;
    vec3 ta = (-half_size - from) * inv;
    vec3 tb = (half_size - from) * inv;
    vec3 tmin = min(ta, tb), tmax = max(ta, tb);
    float s_enter = max(max(tmin.x, tmin.y), tmin.z);
    float s_exit = min(min(tmax.x, tmax.y), tmax.z);
    float s_near = frame.eye_near.w / max(r.cos_view, 1e-6) - t_from;
    s_enter = max(s_enter, s_near);
    if (s_enter > s_exit && !keep) discard;
    r.t_start = t_from + s_enter;
    r.start = from + s_enter * r.dir;
    r.t_exit = t_from + s_exit;
    return r;
}

BoxRay box_ray() {
    return box_ray_through(vec3(0.0), false);
}

// Distance from the eye to where the ray leaves the box.
float box_exit(BoxRay r) {
    return r.t_exit;
}
#else
BoxRay box_ray() {
    BoxRay r;
    float t_frag = fragment_ray(r);
    if (v_inside == 0u) {
        // The fragment lies on the front face where the ray enters: start there, a point given
        // relative to the glyph (precise however far the eye is).
        r.t_start = t_frag;
        r.start = v_local;
    } else {
        // Mirrored box: start where the ray enters the box (slab test), or at the near plane.
        vec3 half_size = v_radii * BOX_MARGIN;
        vec3 safe_dir = mix(r.dir, vec3(1e-30), equal(r.dir, vec3(0.0)));
        vec3 ta = (-half_size - r.origin) / safe_dir;
        vec3 tb = (half_size - r.origin) / safe_dir;
        vec3 tmin = min(ta, tb);
        float t_enter = max(max(tmin.x, tmin.y), tmin.z);
        r.t_start = max(t_enter, frame.eye_near.w / max(r.cos_view, 1e-6));
        r.start = r.origin + r.t_start * r.dir;
    }
    return r;
}

// Distance from the eye to where the ray leaves the box (slab test).
float box_exit(BoxRay r) {
    vec3 half_size = v_radii * BOX_MARGIN;
    vec3 safe_dir = mix(r.dir, vec3(1e-30), equal(r.dir, vec3(0.0)));
    vec3 ta = (-half_size - r.origin) / safe_dir;
    vec3 tb = (half_size - r.origin) / safe_dir;
    vec3 tmax = max(ta, tb);
    return min(min(tmax.x, tmax.y), tmax.z);
}
#endif  // QUAD_PROXY

// Reversed-Z depth of a point at distance t along the ray.
float ray_depth(BoxRay r, float t) {
    if (ORTHOGRAPHIC == 1u) return ortho_depth(t);
    return frame.eye_near.w / (t * r.cos_view);
}

#ifdef EFFECT_MAPS
// The shaded colour c of glyph `glyph` at unit-frame direction u (any length), unit normal n
// (glyph frame),
// with the effects the pipeline was built for (EFFECT_AO, EFFECT_SHADOWS), still distinct from
// the background (shading.glsl). v_light_local: the light in the glyph's frame.
vec3 apply_effects(vec3 c, uint glyph, vec3 u, vec3 n) {
#ifdef EFFECT_SHADOWS
    vec4 light = v_light_local;
#else
    vec4 light = vec4(0.0);
#endif
    float f = pipeline_effect_factor(frame_effect_maps(), effect_map_resolution(), glyph, u, n,
                                     light);
    return distinct_from_background(c * f);
}
#endif

#ifdef EFFECT_AA
// Antialiasing's record of this fragment (common/antialias.glsl): the nearest glyph per pixel,
// whatever order the fragments come in (the depth test's own winner: same depth, same order).
void aa_record(float depth) {
    uvec2 p = uvec2(gl_FragCoord.xy);
    atomicMax(frame_aa_vis().px[p.y * effect_target_width() + p.x], aa_word(depth, v_glyph));
}
#endif

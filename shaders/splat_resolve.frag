#version 450
// Shades each pixel the visibility buffer covers, once: the nearest glyph's hit is found again
// at the pixel centre (the same test the splat made), lit, and written with the depth the
// splat kept, so the raster half of the hybrid (large glyphs, cones) is depth-tested against it.
#include "common/glyph.glsl"
#include "common/splat.glsl"

// Everything per frame in push constants (uniform, cheap on a CPU rasterizer; engine:
// render::splat::ResolveFrame). `background` is where shading.glsl expects it.
layout(push_constant) uniform Frame {
    vec4 row0, row1, row3;  // the view-projection's rows, as the splat pass gets them
    vec4 eye_near;
    vec4 background;        // with effects, w: the effect maps' resolution (u32 bits)
    uvec2 size;
    Visibility vis;
    Instances instances;
    Tiles tiles;     // read by the vertex shader
    uint64_t effect_maps;   // with effects (the debug attachment's shading), their address
} frame;

#include "common/shading.glsl"
#ifdef EFFECT_MAPS
#include "common/effects.glsl"
#endif

layout(location = 0) out vec4 out_color;
#ifdef DEBUG_OUTPUTS
layout(location = 1) out vec4 out_debug;
#endif

void main() {
    uvec2 pixel = uvec2(gl_FragCoord.xy);
    uint64_t v = frame.vis.px[pixel.y * frame.size.x + pixel.x];
    if (v == 0ul) discard;
    float kept_depth = uintBitsToFloat(uint(v >> 32));
#ifndef DEBUG_OUTPUTS
    // The splat shaded the nearest hit already: colour in the low word.
    out_color = unpackUnorm4x8(uint(v & 0xFFFFFFFFul));
    gl_FragDepth = kept_depth;
#else
    uint index = uint(v & 0xFFFFFFFFul) - 1u;
    float depth = uintBitsToFloat(uint(v >> 32));
    SplatView view = splat_view_rows(frame.row0, frame.row1, frame.row3, frame.eye_near,
                                     frame.size);
    Glyph g = load_glyph(frame.instances, index);
    GlyphRays rays = glyph_rays(g, view.eye);
    vec3 dir = pixel_ray(view, pixel);
    vec3 from_eye = pixel_origin(view, pixel) - view.eye;
    vec3 q;
    uint steps;
    float s = glyph_hit(rays, from_eye, dir, q, steps);
    if (s < 0.0) {
        // The same test found a hit in the splat pass; should rounding differ here, take the
        // point at the kept depth (on the surface to within the march's epsilon).
        s = splat_view_depth(view, depth);
        q = rays.o + rays.to_unit * from_eye + s * (rays.to_unit * dir);
    }
    vec3 inv_r = 1.0 / g.radii;
    vec3 n = q * inv_r;  // glyph-frame normal ∝ Λ⁻² p = Λ⁻¹ q
    vec3 view_dir = transpose(g.R) * normalize(dir);
    vec3 color = shade(g.color, normalize(n), -view_dir);
#ifdef EFFECT_MAPS
    // As the splat pass shades without the debug attachment (ellipsoid_splat.comp, pack_hit).
    EffectMaps maps = EffectMaps(frame.effect_maps);
#ifdef EFFECT_SHADOWS
    vec4 light = effect_light(maps);
    vec4 light_local = vec4(transpose(g.R) * light.xyz, light.w);
#else
    vec4 light_local = vec4(0.0);
#endif
    uint resolution = floatBitsToUint(frame.background.w) & 0xFFu;  // frame.glsl's low byte
    float f = pipeline_effect_factor(maps, resolution, index, q, normalize(n), light_local);
    color = distinct_from_background(color * f);
#endif
    out_color = vec4(color, 1.0);
    gl_FragDepth = depth;
#ifdef DEBUG_OUTPUTS
    out_debug = debug_output(normalize(g.R * n), float(steps), max(max(g.radii.x, g.radii.y), g.radii.z));
#endif
#endif  // DEBUG_OUTPUTS
}

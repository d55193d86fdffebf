// Lighting shared by every method, so their images can be compared pixel by pixel:
// Blinn-Phong with a headlight, and an ambient term so a glyph is never black.

// A glyph pixel must never equal the background after 8-bit quantisation: "pixels that differ
// from the background" is the glyph's coverage (README, scene contract).
vec3 distinct_from_background(vec3 c) {
    vec3 bg = frame.background.rgb;
    if (all(lessThan(abs(c - bg) * 255.0, vec3(1.5)))) {
        c.g = bg.g < 0.5 ? bg.g + 3.0 / 255.0 : bg.g - 3.0 / 255.0;
    }
    return c;
}

#ifdef DEBUG_OUTPUTS
// The debug attachment: world normal in octahedral encoding (xy), marching steps (z), and the
// size (largest radius) of the glyph drawn (w), so errors can be judged relative to it.
vec4 debug_output(vec3 n, float steps, float size) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 e = n.z >= 0.0 ? n.xy : (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return vec4(e, steps, size);
}
#endif

// diffuse: |cos| of the angle between the surface normal and the direction to the eye (the
// light sits at the eye; inside views, the camera within a glyph, light the inner side).
vec3 shade_cos(vec3 base, float diffuse) {
    // Half vector == v for a headlight; diffuse^48 by squaring (pow is exp2∘log2, costly on
    // CPU rasterizers).
    float d3 = diffuse * diffuse * diffuse;
    float d6 = d3 * d3, d12 = d6 * d6, d24 = d12 * d12;
    float specular = d24 * d24;
    vec3 c = base * (0.25 + 0.75 * diffuse) + vec3(0.25 * specular);
    return distinct_from_background(clamp(c, 0.0, 1.0));
}

// n: unit surface normal, v: unit direction towards the eye.
vec3 shade(vec3 base, vec3 n, vec3 v) {
    // (Flipped rather than abs(): the same value, and 4 % fewer instructions per frame for the
    // box-proxy march on lavapipe, where the two compile differently.)
    if (dot(n, v) < 0.0) n = -n;
    return shade_cos(base, max(dot(n, v), 0.0));
}

#version 450
// One orientation letter (engine: render::label_overlay): the screen rectangle of its 5×7 ink
// cells and the one-cell outline around them, in pixels.

layout(push_constant) uniform Label {
    ivec4 place;  // left column and top row of the ink, cell size in pixels, unused
    uvec2 rows;   // the font's rows, a byte each: rows 0–3 in x (row 0 lowest), 4–6 in y
    uvec2 size;   // the target's width and height
} l;

void main() {
    // Corners 0..5 of two triangles: (0,0) (1,0) (0,1), (0,1) (1,0) (1,1).
    const vec2 corner[6] = vec2[](vec2(0, 0), vec2(1, 0), vec2(0, 1), vec2(0, 1), vec2(1, 0),
                                  vec2(1, 1));
    int s = l.place.z;
    vec2 lo = vec2(l.place.xy - ivec2(s));
    vec2 hi = vec2(l.place.xy + ivec2(6 * s, 8 * s));
    vec2 px = mix(lo, hi, corner[gl_VertexIndex]);
    // Vulkan's framebuffer y points down, as the image's rows do. Depth 0: the letters are an
    // overlay, not geometry (the read-back depth there says "nothing drawn").
    gl_Position = vec4(px / vec2(l.size) * 2.0 - 1.0, 0.0, 1.0);
}

#version 450
// One orientation letter: ink where the font's cell is set, the outline colour on pixels
// within one cell of ink, nothing elsewhere: the pixels render::labels::draw_orientation_labels
// writes on the CPU.

layout(push_constant) uniform Label {
    ivec4 place;
    uvec2 rows;
    uvec2 size;
} l;

layout(location = 0) out vec4 out_color;
#ifdef DEBUG_OUTPUTS
layout(location = 1) out vec4 out_debug;
#endif

// Whether pixel p is ink. Cells are floor((p − place) / s); p lies at most two cells before the
// letter, so the division is done on a non-negative number.
bool ink(ivec2 p) {
    int s = l.place.z;
    ivec2 cell = (p - l.place.xy + ivec2(4 * s)) / s - 4;
    if (cell.x < 0 || cell.y < 0 || cell.x >= 5 || cell.y >= 7) return false;
    uint word = cell.y < 4 ? l.rows.x : l.rows.y;
    uint row = (word >> (8u * uint(cell.y & 3))) & 0xFFu;
    return ((row >> uint(4 - cell.x)) & 1u) == 1u;
}

void main() {
    ivec2 p = ivec2(gl_FragCoord.xy);
    int s = l.place.z;
    vec3 color;
    if (ink(p)) {
        color = vec3(235.0 / 255.0);
    } else {
        bool near_ink = false;
        for (int dy = -s; dy <= s && !near_ink; ++dy) {
            for (int dx = -s; dx <= s && !near_ink; ++dx) {
                near_ink = ink(p + ivec2(dx, dy));
            }
        }
        if (!near_ink) discard;
        color = vec3(0.0);
    }
    out_color = vec4(color, 1.0);
#ifdef DEBUG_OUTPUTS
    out_debug = vec4(0.0);
#endif
}

#version 450
// One quad per 16×16-pixel tile of the target (instance = tile), collapsed where no splatted
// glyph reached the tile: the resolve pass visits only the pixels that may be covered.
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer Tiles {
    uint t[];
};
const uint TILE = 16u;

// The resolve's push constants (engine: render::splat::ResolveFrame); only `size` and `tiles`
// are read here.
layout(push_constant) uniform Frame {
    vec4 row0, row1, row3;
    vec4 eye_near;
    vec4 background;
    uvec2 size;
    uint64_t vis;
    uint64_t instances;
    Tiles tiles;
} frame;

void main() {
    uvec2 size = frame.size;
    uint tiles_per_row = (size.x + TILE - 1u) / TILE;
    uint tile = gl_InstanceIndex;
    if (frame.tiles.t[tile] == 0u) {
        gl_Position = vec4(2.0, 2.0, 0.5, 1.0);  // degenerate: no fragments
        return;
    }
    // Corners 0..5 of two triangles: (0,0) (1,0) (0,1), (0,1) (1,0) (1,1).
    const uvec2 corner[6] = uvec2[](uvec2(0, 0), uvec2(1, 0), uvec2(0, 1), uvec2(0, 1),
                                    uvec2(1, 0), uvec2(1, 1));
    uvec2 px = min((uvec2(tile % tiles_per_row, tile / tiles_per_row) + corner[gl_VertexIndex])
                   * TILE, size);
    gl_Position = vec4(vec2(px) / vec2(size) * 2.0 - 1.0, 0.5, 1.0);
}

#version 460
// Min and max texel of each brick of B^3 voxels, with a one-voxel apron on every side: any
// trilinear sample whose position lies in the brick mixes only these voxels.
//
// Texel fetches are what this costs (on lavapipe about 4 ns each, the rest a tenth of that),
// so no texel is fetched for more than one brick along x or z:
// - `layers`: one invocation per run of up to RUN bricks along z walks it slice by slice, each
//   slice's rows fetched once and added to the bricks whose core or apron the slice lies in.
//   It fetches only the brick's own B columns along x, over the apron's B + 2 rows in y and
//   slices in z, and keeps three results: the core, its first column and its last.
// - `apron`: then adds the x apron, the last column of the brick before and the first of the
//   brick after (both over the same rows and slices).
// Each brick fetches B^2 (B + 2) (1 + 2 / (B RUN)) texels, where fetching its whole window
// took (B + 2)^3: 99 against 216 at B = 4 (1.0 s against 1.96 s for 512^3 on lavapipe).
//! variant layers LAYERS
//! variant apron APRON

layout(local_size_x = 64) in;

layout(set = 0, binding = 0) uniform sampler3D volume;
layout(set = 0, binding = 1, std430) buffer MinMax { vec2 minmax[]; };
// The first and last columns' ranges, kept until `apron` (the distance passes' pair buffers).
layout(set = 0, binding = 2, std430) buffer First { vec2 first_column[]; };
layout(set = 0, binding = 3, std430) buffer Last { vec2 last_column[]; };
layout(push_constant) uniform Push {
    uvec4 bricks;  // xyz: brick grid
} push;
// B, a constant so that the loops over a brick unroll (2x faster on lavapipe than B from the
// push constants).
layout(constant_id = 0) const int BRICK = 4;

// Bricks along z per `layers` invocation: enough invocations for a GPU, few extra slices
// (skipping.rs MINMAX_RUN).
layout(constant_id = 1) const uint RUN = 16u;
const vec2 EMPTY = vec2(3.0e38, -3.0e38);

vec2 join(vec2 a, vec2 b) {
    return vec2(min(a.x, b.x), max(a.y, b.y));
}

void main() {
    // Dispatched as a 2-D grid of groups so that large grids stay within the group-count limit.
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    uvec3 grid = push.bricks.xyz;
    uint layer = grid.x * grid.y;
#ifdef APRON
    if (index >= layer * grid.z) {
        return;
    }
    uint x = index % grid.x;
    vec2 range = minmax[index];
    if (x > 0u) {
        range = join(range, last_column[index - 1u]);
    }
    if (x + 1u < grid.x) {
        range = join(range, first_column[index + 1u]);
    }
    minmax[index] = range;
#else
    uint runs = (grid.z + RUN - 1u) / RUN;
    if (index >= layer * runs) {
        return;
    }
    uint column = index % layer;
    uvec2 brick = uvec2(column % grid.x, column / grid.x);
    uint first_brick = index / layer * RUN;
    uint last_brick = min(first_brick + RUN, grid.z) - 1u;
    ivec3 dims = textureSize(volume, 0);
    // Clamped texels repeat ones inside the same window, so the loops need no bounds.
    int x0 = int(brick.x) * BRICK;
    int y0 = int(brick.y) * BRICK - 1;
    int first_slice = max(int(first_brick) * BRICK - 1, 0);
    int last_slice = min(int(last_brick) * BRICK + BRICK, dims.z - 1);
    // Per kept result: the brick being filled, and the next one from the slice below it.
    vec2 core = EMPTY, first = EMPTY, last = EMPTY;
    vec2 next_core = EMPTY, next_first = EMPTY, next_last = EMPTY;
    for (int z = first_slice; z <= last_slice; ++z) {
        vec2 slice_core = EMPTY, slice_first = EMPTY, slice_last = EMPTY;
        for (int y = 0; y < BRICK + 2; ++y) {
            int row = clamp(y0 + y, 0, dims.y - 1);
            for (int x = 0; x < BRICK; ++x) {
                float v = texelFetch(volume, ivec3(min(x0 + x, dims.x - 1), row, z), 0).r;
                slice_core = join(slice_core, vec2(v));
                if (x == 0) {
                    slice_first = join(slice_first, vec2(v));
                }
                if (x == BRICK - 1) {
                    slice_last = join(slice_last, vec2(v));
                }
            }
        }
        uint c = uint(z / BRICK);
        if (z % BRICK == 0) {
            // This slice is the apron above the brick before, then the next brick's first.
            if (c > first_brick) {
                uint done = column + layer * (c - 1u);
                minmax[done] = join(core, slice_core);
                first_column[done] = join(first, slice_first);
                last_column[done] = join(last, slice_last);
            }
            core = next_core;
            first = next_first;
            last = next_last;
        }
        if (c >= first_brick && c <= last_brick) {
            core = join(core, slice_core);
            first = join(first, slice_first);
            last = join(last, slice_last);
        }
        if (z % BRICK == BRICK - 1) {
            // The apron below the next brick.
            next_core = slice_core;
            next_first = slice_first;
            next_last = slice_last;
        }
    }
    if (int(last_brick) * BRICK + BRICK > dims.z - 1) {
        // The volume ends before the last brick's apron above it.
        uint done = column + layer * last_brick;
        minmax[done] = core;
        first_column[done] = first;
        last_column[done] = last;
    }
#endif
}

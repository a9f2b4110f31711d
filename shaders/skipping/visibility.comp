#version 460
// Whether each brick is visible under the transfer function: some opacity in the brick's
// scalar range is above zero. Run whenever the transfer function changes; distance.comp then
// turns the flags ((0, FAR) visible, (FAR, 0) empty) into each brick's distances to a visible
// and to an empty one.
//! variant bins BINS
//! variant bricks BRICKS

layout(local_size_x = 64) in;

const uint BIN_COUNT = 256u;
// "No brick of that kind yet" before distance.comp measures how far the nearest is: above any
// grid's extent (16384 voxels in bricks of at least 1).
const uint FAR = 65535u;

layout(set = 0, binding = 0) uniform sampler1D transfer;
layout(set = 0, binding = 1, std430) buffer Bins { float bins[]; };
layout(set = 0, binding = 2, std430) readonly buffer MinMax { vec2 minmax[]; };
layout(set = 0, binding = 3, std430) writeonly buffer Flags { uvec2 flags[]; };
layout(push_constant) uniform Push {
    vec4 mapping;  // xy: s = (texel - x) * y (before clamping)
    uint count;    // bricks
} push;

void main() {
    // Dispatched as a 2-D grid of groups so that large grids stay within the group-count limit.
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
#ifdef BINS
    // Bin b covers s in [b, b + 1] / 256: the largest optical depth of the table entries that
    // linear filtering can mix there (entries at i / (n - 1), one more on either side).
    if (index >= BIN_COUNT) {
        return;
    }
    int n = textureSize(transfer, 0);
    float scale = float(n - 1) / float(BIN_COUNT);
    int first = max(int(floor(float(index) * scale)), 0);
    int last = min(int(ceil(float(index + 1u) * scale)), n - 1);
    float depth = 0.0;
    for (int i = first; i <= last; ++i) {
        depth = max(depth, texelFetch(transfer, i, 0).a);
    }
    bins[index] = depth;
#else
    if (index >= push.count) {
        return;
    }
    // A minimum above the maximum: a cell with nothing to sample (a brick not in the pool).
    if (minmax[index].x > minmax[index].y) {
        flags[index] = uvec2(FAR, 0u);
        return;
    }
    vec2 range = (minmax[index] - push.mapping.x) * push.mapping.y;
    float lo = clamp(min(range.x, range.y), 0.0, 1.0);
    float hi = clamp(max(range.x, range.y), 0.0, 1.0);
    uint first = min(uint(floor(lo * float(BIN_COUNT))), BIN_COUNT - 1u);
    uint last = min(uint(floor(hi * float(BIN_COUNT))), BIN_COUNT - 1u);
    bool visible = false;
    for (uint b = first; b <= last; ++b) {
        visible = visible || bins[b] > 0.0;
    }
    flags[index] = visible ? uvec2(0u, FAR) : uvec2(FAR, 0u);
#endif
}

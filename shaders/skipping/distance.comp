#version 460
// One axis of each brick's Chebyshev (L-infinity) distances, in bricks, to the nearest visible
// brick (x) and to the nearest empty one (y) (Cohen and Sheffer's proximity clouds, for both
// kinds): run along x, y and z in turn from (0, FAR) for a visible brick and (FAR, 0) for an
// empty one, each pass takes min over its row of max(|offset|, input). A brick at distance
// d >= 1 from the other kind is the centre of a cube of 2d - 1 bricks on a side all of its
// own kind, which a ray crosses without looking at the grid again. The `combine` variant then
// packs the pair for the ray casters: an empty brick's distance to a visible one, or a visible
// brick's distance to an empty one with VISIBLE set.
//! variant axis AXIS
//! variant combine COMBINE

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Source { uvec2 source[]; };
layout(set = 0, binding = 1, std430) writeonly buffer Destination { uvec2 destination[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Packed { uint packed_distance[]; };
layout(push_constant) uniform Push {
    uvec4 grid;  // xyz: brick grid; w: the axis of this pass
} push;

// Set in a visible brick's packed distance (march.glsl reads it); distances stay below it.
const uint VISIBLE = 65536u;

void main() {
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    uvec3 grid = push.grid.xyz;
    if (index >= grid.x * grid.y * grid.z) {
        return;
    }
#ifdef COMBINE
    uvec2 d = min(source[index], uvec2(VISIBLE - 1u));
    packed_distance[index] = d.x == 0u ? VISIBLE | d.y : d.x;
#else
    uvec3 brick = uvec3(index % grid.x, (index / grid.x) % grid.y, index / (grid.x * grid.y));
    uint axis = push.grid.w;
    uint along = brick[axis];
    uint stride = axis == 0u ? 1u : (axis == 1u ? grid.x : grid.x * grid.y);
    uint row = index - along * stride;
    uvec2 nearest = source[index];
    for (uint i = 0u; i < grid[axis]; ++i) {
        uint offset = i > along ? i - along : along - i;
        nearest = min(nearest, max(uvec2(offset), source[row + i * stride]));
    }
    destination[index] = nearest;
#endif
}

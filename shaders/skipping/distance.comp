#version 460
// One axis of the bricks' Chebyshev (L-infinity) distance, in bricks, to the nearest visible
// brick (Cohen and Sheffer's proximity clouds): run along x, y and z in turn, from 0 for a
// visible brick and FAR for an empty one, each pass takes min over its row of
// max(|offset|, input). A brick at distance d >= 1 is the centre of a cube of 2d - 1 bricks
// on a side, all empty, which a ray crosses in one jump.

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Source { uint source[]; };
layout(set = 0, binding = 1, std430) writeonly buffer Destination { uint destination[]; };
layout(push_constant) uniform Push {
    uvec4 grid;  // xyz: brick grid; w: the axis of this pass
} push;

void main() {
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    uvec3 grid = push.grid.xyz;
    if (index >= grid.x * grid.y * grid.z) {
        return;
    }
    uvec3 brick = uvec3(index % grid.x, (index / grid.x) % grid.y, index / (grid.x * grid.y));
    uint axis = push.grid.w;
    uint along = brick[axis];
    uint stride = axis == 0u ? 1u : (axis == 1u ? grid.x : grid.x * grid.y);
    uint row = index - along * stride;
    uint nearest = source[index];
    for (uint i = 0u; i < grid[axis]; ++i) {
        uint offset = i > along ? i - along : along - i;
        nearest = min(nearest, max(offset, source[row + i * stride]));
    }
    destination[index] = nearest;
}

#version 460
// Min and max texel of each brick of B^3 voxels, with a one-voxel apron on every side: any
// trilinear sample whose position lies in the brick mixes only these voxels.

layout(local_size_x = 64) in;

layout(set = 0, binding = 0) uniform sampler3D volume;
layout(set = 0, binding = 1, std430) writeonly buffer MinMax { vec2 minmax[]; };
layout(push_constant) uniform Push {
    uvec4 bricks;  // xyz: brick grid; w: brick size B
} push;

void main() {
    // Dispatched as a 2-D grid of groups so that large grids stay within the group-count limit.
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    uvec3 grid = push.bricks.xyz;
    if (index >= grid.x * grid.y * grid.z) {
        return;
    }
    ivec3 brick = ivec3(index % grid.x, (index / grid.x) % grid.y, index / (grid.x * grid.y));
    ivec3 dims = textureSize(volume, 0);
    int size = int(push.bricks.w);
    ivec3 lo = max(brick * size - 1, ivec3(0));
    ivec3 hi = min(brick * size + size, dims - 1);
    float low = 3.0e38;
    float high = -3.0e38;
    for (int z = lo.z; z <= hi.z; ++z) {
        for (int y = lo.y; y <= hi.y; ++y) {
            for (int x = lo.x; x <= hi.x; ++x) {
                float v = texelFetch(volume, ivec3(x, y, z), 0).r;
                low = min(low, v);
                high = max(high, v);
            }
        }
    }
    minmax[index] = vec2(low, high);
}

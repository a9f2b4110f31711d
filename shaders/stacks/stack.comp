#version 460
// One slice stack of object-aligned 2D slicing (docs/MODEL.md §4): layer l of the stack across
// axis a is the volume's voxel slice l across a, its texels the voxels of that slice with the
// other two axes in order (x before y before z). A copy, texel for texel: the source's values
// (scalars, or classified RGBA under pre-interpolative classification) are stored unchanged.
//! variant r8 FORMAT=r8
//! variant r16 FORMAT=r16
//! variant r32f FORMAT=r32f
//! variant rgba16f FORMAT=rgba16f
//! variant rgba8 FORMAT=rgba8

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(set = 0, binding = 0) uniform sampler3D source;
layout(set = 0, binding = 1, FORMAT) uniform writeonly image2DArray stack;
layout(push_constant) uniform Push {
    uint axis; // 0, 1, 2: the stack across x, y, z
} push;

void main() {
    ivec3 size = imageSize(stack); // (width, height, layers)
    ivec3 texel = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(texel, size))) {
        return;
    }
    int u = texel.x;
    int v = texel.y;
    int l = texel.z;
    ivec3 voxel = push.axis == 0u ? ivec3(l, u, v) : (push.axis == 1u ? ivec3(u, l, v) : ivec3(u, v, l));
    imageStore(stack, texel, texelFetch(source, voxel, 0));
}

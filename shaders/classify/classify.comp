#version 460
// Pre-interpolative classification (docs/MODEL.md §3): each voxel's windowed scalar through the
// transfer table, stored premultiplied (a r, a g, a b, a) with a the opacity per opacity unit,
// in the classified volume the renderers then interpolate instead of the scalar.
//! variant rgba16f RGBA16F
//! variant rgba8 RGBA8

layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

layout(set = 0, binding = 0) uniform sampler3D volume;
layout(set = 0, binding = 1) uniform sampler1D transfer;
#ifdef RGBA8
layout(set = 0, binding = 2, rgba8) uniform writeonly image3D classified;
#else
layout(set = 0, binding = 2, rgba16f) uniform writeonly image3D classified;
#endif
layout(push_constant) uniform Push {
    vec4 params;  // x, y: s = clamp((texel - x) * y, 0, 1); z: table size
} push;

void main() {
    ivec3 size = imageSize(classified);
    ivec3 voxel = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(voxel, size))) {
        return;
    }
    float s = clamp((texelFetch(volume, voxel, 0).r - push.params.x) * push.params.y, 0.0, 1.0);
    float n = push.params.z;
    // The table holds (r, g, b, optical depth of one opacity unit); the voxel keeps the opacity.
    vec4 tf = textureLod(transfer, (s * (n - 1.0) + 0.5) / n, 0.0);
    float a = 1.0 - exp(-tf.a);
    imageStore(classified, voxel, vec4(a * tf.rgb, a));
}

#version 460
// The precomputed gradient volume: per voxel, docs/MODEL.md §5's central-difference gradient of the
// windowed scalar (xyz) and the scalar itself (w), so one filtered fetch gives both.

layout(local_size_x = 4, local_size_y = 4, local_size_z = 4) in;

layout(set = 0, binding = 0) uniform sampler3D volume;
layout(set = 0, binding = 1, rgba16f) uniform writeonly image3D gradients;
layout(push_constant) uniform Push {
    vec4 mapping;        // xy: s = clamp((texel - x) * y, 0, 1)
    vec4 twice_spacing;  // xyz: 2 * spacing
} push;

float scalar_at_texture(vec3 t) {
    return clamp((textureLod(volume, t, 0.0).r - push.mapping.x) * push.mapping.y, 0.0, 1.0);
}

#include "../common/shading.glsl"

void main() {
    ivec3 size = imageSize(gradients);
    ivec3 voxel = ivec3(gl_GlobalInvocationID);
    if (any(greaterThanEqual(voxel, size))) {
        return;
    }
    vec3 inv = 1.0 / vec3(size);
    vec3 t = (vec3(voxel) + 0.5) * inv;
    vec3 g = central_gradient(t, inv, push.twice_spacing.xyz);
    imageStore(gradients, voxel, vec4(g, scalar_at_texture(t)));
}

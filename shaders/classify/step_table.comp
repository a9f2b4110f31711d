#version 460
// The step table (docs/MODEL.md §2, "The step table"): entry i is the transfer table's entry i
// with its optical depth per opacity unit turned into the opacity of one ray-casting step,
// 1 - exp(-depth step / unit), so that a segment of that length needs no `exp`.

layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;

layout(set = 0, binding = 0) uniform sampler1D transfer;
layout(set = 0, binding = 1, rgba32f) uniform writeonly image1D table;
layout(push_constant) uniform Push {
    vec4 params;  // x: the step over the opacity unit, as the ray caster's uniforms hold both
} push;

#include "../common/optics.glsl"

void main() {
    int entry = int(gl_GlobalInvocationID.x);
    if (entry >= imageSize(table)) {
        return;
    }
    vec4 tf = texelFetch(transfer, entry, 0);
    imageStore(table, entry, vec4(tf.rgb, opacity_of_depth(tf.a * push.params.x)));
}

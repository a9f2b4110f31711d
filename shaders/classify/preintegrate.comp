#version 460
// The pre-integration table (Engel, Kraus and Ertl 2001; docs/MODEL.md §3): entry (i, j) is the
// segment of length L along which the scalar runs linearly from s_f = i / (N - 1) to
// s_b = j / (N - 1), integrated through the transfer table front to back: its premultiplied
// colour (rgb) and its optical depth (a), which a shorter or longer segment scales.

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(set = 0, binding = 0) uniform sampler1D transfer;
layout(set = 0, binding = 1, rgba32f) uniform writeonly image2D table;
layout(push_constant) uniform Push {
    vec4 params;  // x: L in opacity units; y: transfer table size; z: sub-steps per unit of s
} push;

void main() {
    ivec2 size = imageSize(table);
    ivec2 entry = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(entry, size))) {
        return;
    }
    float front = float(entry.x) / float(size.x - 1);
    float back = float(entry.y) / float(size.y - 1);
    float n = push.params.y;
    // Midpoint sub-steps as fine as the transfer table's entries along s (between which the
    // integrand is linear in s), up to params.z per unit of s, and at least 16 along the segment.
    int steps = max(16, int(ceil(abs(back - front) * push.params.z)));
    float units = push.params.x / float(steps);
    vec3 colour = vec3(0.0);
    float transmittance = 1.0;
    float depth = 0.0;
    for (int k = 0; k < steps; ++k) {
        float s = mix(front, back, (float(k) + 0.5) / float(steps));
        vec4 tf = textureLod(transfer, (s * (n - 1.0) + 0.5) / n, 0.0);
        float tau = tf.a * units;
        float alpha = tau < 1.0e-3 ? tau * (1.0 - tau * (0.5 - tau / 6.0)) : 1.0 - exp(-tau);
        colour += transmittance * alpha * tf.rgb;
        transmittance *= 1.0 - alpha;
        depth += tau;
    }
    imageStore(table, entry, vec4(colour, min(depth, 1.0e30)));
}

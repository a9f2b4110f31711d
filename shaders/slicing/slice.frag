#version 460
// One slice fragment: reconstruct, classify after interpolation (SPEC §3), and correct the
// opacity for the length of ray this sample stands for. That length is the slice spacing
// divided by the cosine between the fragment's ray and the view direction, and it is clipped
// to the box: the first sample inside the box along a ray covers from the ray's entry (or the
// eye), the last up to its exit, so a constant volume integrates exactly.
//! variant emission EMISSION
//! variant scalar SCALAR

#include "../common/frame.glsl"
#include "../common/optics.glsl"

layout(location = 0) in vec3 world;
layout(location = 0) out vec4 color;

void main() {
    float s = scalar_at(world);
#ifdef SCALAR
    if (!inside_box(world)) {
        discard; // in the proxy's margin
    }
    color = vec4(s, s, s, float(frame.counts.z));
#else
    vec4 tf = classify(s);
    vec3 f = frame.forward.xyz;
    vec3 eye = frame.eye.xyz;
    vec3 dir;
    vec3 origin;
    float t_sample;
    if (frame.eye.w > 0.5) {
        dir = normalize(world - eye);
        origin = eye;
        t_sample = length(world - eye);
    } else {
        dir = f;
        t_sample = dot(world - eye, f);
        origin = world - t_sample * f;
    }
    float spacing = frame.forward.w / max(dot(dir, f), 1.0e-6);
    vec2 range = box_range(origin, dir, frame.half_extent.xyz);
    if (t_sample < range.x || t_sample > range.y) {
        discard; // in the proxy's margin (or behind the eye): this sample stands for nothing
    }
    // The neighbouring slices' samples on this ray lie at t_sample -+ spacing; where one of them
    // falls outside the box (it is discarded by the test above), this sample covers up to the
    // box's boundary instead of half-way.
    float start = (t_sample - spacing < range.x) ? range.x : t_sample - 0.5 * spacing;
    float end = (t_sample + spacing > range.y) ? range.y : t_sample + 0.5 * spacing;
    float tau = tf.a * max(end - start, 0.0) * frame.params.z;
    float alpha = opacity_of_depth(tau);
    color = vec4(tf.rgb * alpha, alpha);
#endif
}

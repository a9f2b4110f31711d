#version 460
// MIP / MinIP resolve: the blended extremum of s per pixel, classified as docs/MODEL.md §3
// defines, (A_m c(s_m), A_m) with A_m = a(s_m), blended over the target (nothing where no
// slice covered the pixel).

#include "../common/frame.glsl"

layout(set = 0, binding = 3) uniform sampler2D extremum;
layout(location = 0) out vec4 color;

void main() {
    vec4 texel = texelFetch(extremum, ivec2(region_pixel(gl_FragCoord.xy)), 0);
    bool covered = abs(texel.a - float(frame.counts.z)) < 0.5;
    if (!covered) {
        color = vec4(0.0);
        return;
    }
    vec4 tf = classify(texel.r);
    float a = 1.0 - exp(-tf.a);
    color = vec4(a * tf.rgb, a);
}

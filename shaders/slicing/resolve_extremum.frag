#version 460
// MIP / MinIP resolve: the blended extremum of s per pixel, classified as SPEC §3 defines:
// A_m * c(s_m) + (1 - A_m) * background with A_m = a(s_m); background where no slice covered.

#include "../common/frame.glsl"

layout(set = 0, binding = 3) uniform sampler2D extremum;
layout(location = 0) out vec4 color;

void main() {
    vec4 texel = texelFetch(extremum, ivec2(gl_FragCoord.xy), 0);
    bool covered = abs(texel.a - float(frame.counts.z)) < 0.5;
    if (!covered) {
        color = vec4(frame.background.rgb, 0.0);
        return;
    }
    vec4 tf = classify(texel.r);
    float a = 1.0 - exp(-tf.a);
    color = vec4(a * tf.rgb + (1.0 - a) * frame.background.rgb, a);
}

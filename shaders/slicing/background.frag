#version 460
// The background behind front-to-back compositing: blended under what the slices left
// (colour += (1 - alpha) * background), alpha untouched so it stays 1 - T.

#include "../common/frame.glsl"

layout(location = 0) out vec4 color;

void main() {
    color = vec4(frame.background.rgb, 1.0);
}

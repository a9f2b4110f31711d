#version 460
// The last pass of a method that accumulates in an image of its own: that image's
// premultiplied (C, 1 - T) per pixel, which fixed-function blending composites over the
// host's target (x-ray: multiplies into it).

layout(set = 0, binding = 0) uniform sampler2D accumulated;
layout(location = 0) in vec2 viewport_uv;
layout(location = 0) out vec4 color;

void main() {
    // The pixel centre (x + 1/2) / width, interpolated, times the width: x and a half.
    color = texelFetch(accumulated, ivec2(viewport_uv * vec2(textureSize(accumulated, 0))), 0);
}

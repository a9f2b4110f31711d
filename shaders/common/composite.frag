#version 460
// The last pass of a method that accumulates in an image of its own: that image's
// premultiplied (C, 1 - T) per pixel, which fixed-function blending composites over the
// host's target (x-ray: multiplies into it).

layout(set = 0, binding = 0) uniform sampler2D accumulated;
layout(location = 0) out vec4 color;

void main() {
    color = texelFetch(accumulated, ivec2(gl_FragCoord.xy), 0);
}

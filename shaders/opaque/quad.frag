#version 460
// An opaque quad's fragment: its colour, fully covering (alpha 1).

layout(location = 0) flat in vec3 colour;
layout(location = 0) out vec4 color;

void main() {
    color = vec4(colour, 1.0);
}

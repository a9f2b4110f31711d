#version 460
// One triangle that covers the viewport (vertex i of 3, no vertex buffer), and the position in
// it, [0, 1] across the viewport: what a pass onto a target's region reads an image of the
// region's size at, wherever the region lies.

layout(location = 0) out vec2 viewport_uv;

void main() {
    vec2 p = vec2(float((gl_VertexIndex << 1) & 2), float(gl_VertexIndex & 2));
    viewport_uv = p;
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}

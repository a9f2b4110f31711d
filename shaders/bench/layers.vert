#version 460
// The fill-rate roofline's geometry: instance i of a full-screen triangle (3 vertices, no vertex
// buffer) is layer i; the triangle covers the viewport exactly once, so each instance shades
// every pixel once.

layout(location = 0) flat out uint layer;

void main() {
    vec2 p = vec2(float((gl_VertexIndex << 1) & 2), float(gl_VertexIndex & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
    layer = uint(gl_InstanceIndex);
}

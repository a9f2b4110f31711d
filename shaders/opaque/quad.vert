#version 460
// The headless host's opaque quads (docs/MODEL.md §9), pulled from a buffer: quad q is five
// vec4s, its four corners (xyz, box space) then its colour (rgb); six vertices (two triangles,
// corners 0 1 2 and 0 2 3) each.

layout(set = 0, binding = 0, std430) readonly buffer Quads { vec4 quads[]; };
layout(push_constant) uniform Push { mat4 clip_from_box; } push;
layout(location = 0) flat out vec3 colour;

const uint CORNER[6] = uint[6](0u, 1u, 2u, 0u, 2u, 3u);

void main() {
    uint quad = uint(gl_VertexIndex) / 6u;
    uint corner = CORNER[uint(gl_VertexIndex) % 6u];
    colour = quads[quad * 5u + 4u].rgb;
    gl_Position = push.clip_from_box * vec4(quads[quad * 5u + corner].xyz, 1.0);
}

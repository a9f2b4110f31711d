#version 460
// The volume's box as 12 triangles (vertex i of 36, no vertex buffer), with each face's
// outward normal, so fragment shaders tell front faces from back faces without relying on
// winding.

#include "cast.glsl"

layout(location = 0) out vec3 world;
layout(location = 1) flat out vec3 normal;

const vec2 QUAD[6] = vec2[](vec2(-1.0, -1.0), vec2(1.0, -1.0), vec2(1.0, 1.0),
                            vec2(-1.0, -1.0), vec2(1.0, 1.0), vec2(-1.0, 1.0));

void main() {
    int face = gl_VertexIndex / 6;
    int axis = face / 2;
    float side = (face % 2) == 0 ? -1.0 : 1.0;
    vec2 q = QUAD[gl_VertexIndex % 6];
    vec3 p;
    p[axis] = side;
    p[(axis + 1) % 3] = q.x;
    p[(axis + 2) % 3] = q.y;
    vec3 n = vec3(0.0);
    n[axis] = side;
    world = p * rc.half_extent.xyz;
    normal = n;
    gl_Position = rc.clip_from_world * vec4(world, 1.0);
}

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
    vec4 clip = rc.clip_from_world * vec4(world, 1.0);
    // No depth is kept, so a perspective view clips at the eye (w = 0) rather than at its near
    // plane: at a fov near 180 degrees the rays to the sides meet the faces within the near
    // plane's 1e-3 of the eye plane, and with those fragments clipped they had no exit (from
    // inside at 179.8 degrees, RMSE 0.38). An orthographic view's rays start on its near
    // plane, which still clips.
    bool perspective = rc.eye.w > 0.5;
    gl_Position = perspective ? vec4(clip.xy, 0.5 * clip.w, clip.w) : clip;
}

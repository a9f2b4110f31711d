#version 460
// View-aligned proxy geometry computed here, not on the CPU: instance k is slice k, a plane
// perpendicular to the view direction; vertex i (0..5) of the fan is its i-th intersection
// with the box's edges (the box-plane intersection of Rezk-Salama & Kolb).
//
// With v0 the box corner nearest the viewer and v7 the farthest, three paths of edges lead
// from v0 to v7; along each, depth grows monotonically, so a plane between v0 and v7 cuts each
// path exactly once. Even vertices take those cuts; odd vertices take the cut of one "dashed"
// edge between paths if the plane crosses it, else repeat the previous vertex (a degenerate
// triangle). Walking paths and dashed edges in this order yields the convex polygon in order.

//
// Object-aligned slicing (STACK_PASS) draws instead planes perpendicular to one principal axis,
// each the box's cross-section, a rectangle (docs/MODEL.md §4).

//! variant view VIEW_PASS
//! variant light LIGHT_PASS
//! variant stack STACK_PASS

#include "../common/frame.glsl"

layout(location = 0) out vec3 world;
#ifndef LIGHT_PASS
// The eye's ray to the vertex from its origin, the eye (perspective) or its start on the plane
// through the eye (orthographic, docs/MODEL.md §4): affine in `world`, so interpolated exactly,
// and one square root gives the fragment its ray (shaders/slicing/slice.frag).
layout(location = 1) out vec3 ray;
#endif
#ifdef STACK_PASS
// The plane's layer coordinate in its stack (between two layers where it lies between them).
layout(location = 2) flat out float layer;
#endif

#ifndef LIGHT_PASS
vec3 ray_from_origin(vec3 p) {
    vec3 from_eye = p - frame.eye.xyz;
    vec3 along_view = frame.view_forward.xyz;
    vec3 n = frame.start_plane.xyz;
    float t_orthographic = dot(from_eye, n) / dot(along_view, n);
    return frame.eye.w > 0.5 ? from_eye : t_orthographic * along_view;
}
#endif

// Corner `bits` of the proxy box: +h on axis a where bit a is set. The proxy is the volume's
// box grown by a small fraction of a pixel (`background.w`) so that rasterisation, which snaps
// polygon edges to sub-pixel precision, never drops a pixel whose ray is inside the true box;
// the fragment shader gives the margin's fragments zero weight.
vec3 corner(uint bits) {
    vec3 h = frame.half_extent.xyz + frame.background.w;
    return vec3((bits & 1u) != 0u ? h.x : -h.x,
                (bits & 2u) != 0u ? h.y : -h.y,
                (bits & 4u) != 0u ? h.z : -h.z);
}

// Intersection of the plane dot(n, x) = plane with edge a-b, if it crosses it.
bool cut(vec3 n, float plane, uint a, uint b, out vec3 p) {
    vec3 pa = corner(a);
    vec3 pb = corner(b);
    float da = dot(n, pa);
    float span = dot(n, pb) - da;
    p = pa;
    if (span <= 0.0) {
        return false; // the edge is parallel to the plane
    }
    float lambda = (plane - da) / span;
    p = mix(pa, pb, lambda);
    return lambda >= 0.0 && lambda <= 1.0;
}

// The cut of path `path` (0, 1, 2) from v0 to v7.
vec3 cut_path(vec3 n, float plane, uint path, uint v0) {
    // Axis bits in cyclic order a, b, c: path 0 starts along a, path 1 along b, path 2 along c.
    uint first = 1u << path;             // v1, v2, v3
    uint second = first | (path == 0u ? 4u : first >> 1u); // v4 = a|c, v5 = a|b, v6 = b|c
    vec3 p;
    if (cut(n, plane, v0, v0 ^ first, p)) {
        return p;
    }
    if (cut(n, plane, v0 ^ first, v0 ^ second, p)) {
        return p;
    }
    cut(n, plane, v0 ^ second, v0 ^ 7u, p);
    return p;
}

#ifdef STACK_PASS
void main() {
    uint count = frame.counts.x;
    uint k = uint(gl_InstanceIndex);
    // Front to back: the planes ahead of the eye along the view's axis nearest first, then
    // those behind it (seen only by rays that turn back along the axis) nearest first. A
    // pixel's ray crosses only one of the two groups, so each is in its visibility order.
    uint ordered = frame.counts.y != 0u ? count - 1u - k : k;
    uint behind = frame.counts.w;
    uint ahead = count - behind;
    uint by_depth = ordered < ahead ? behind + ordered : behind - 1u - (ordered - ahead);
    vec3 n = frame.forward.xyz;
    vec3 axis = abs(n);
    // Plane i along the axis in ascending coordinate: the slabs of width forward.w that tile
    // the box from -h, each plane at its slab's centre, moved by stack_layers.w.
    uint i = dot(n, axis) > 0.0 ? by_depth : count - 1u - by_depth;
    float h = dot(frame.half_extent.xyz, axis);
    float along = -h + (float(i) + 0.5) * frame.forward.w + frame.stack_layers.w;
    layer = frame.stack_layers.x + float(i) * frame.stack_layers.y;
    // The cross-section grown by the proxy margin, as a fan of four corners (vertices 4 and 5
    // repeat the last: degenerate triangles, so both slicers draw 6-vertex fans).
    uint v = min(uint(gl_VertexIndex), 3u);
    float su = (v == 1u || v == 2u) ? 1.0 : -1.0;
    float sv = v >= 2u ? 1.0 : -1.0;
    vec3 u_axis = frame.stack_u.xyz;
    vec3 v_axis = frame.stack_v.xyz;
    // Grown further by how far a ray runs sideways between two planes (stack_layers.z), so
    // that the plane before a grazing ray's entry reaches it (shaders/slicing/slice.frag).
    float margin = frame.background.w + frame.stack_layers.z;
    float hu = dot(frame.half_extent.xyz, u_axis) + margin;
    float hv = dot(frame.half_extent.xyz, v_axis) + margin;
    vec3 p = along * axis + su * hu * u_axis + sv * hv * v_axis;
    world = p;
    ray = ray_from_origin(p);
    gl_Position = frame.clip_from_world * vec4(p, 1.0);
}
#else
void main() {
    uint count = frame.counts.x;
    uint k = uint(gl_InstanceIndex);
    uint reversed = count - 1u - k;
    uint slice = frame.counts.y != 0u ? reversed : k;
    float depth = frame.half_extent.w + float(slice) * frame.forward.w;
    vec3 n = frame.forward.xyz;
    float plane = dot(n, frame.eye.xyz) + depth;

    uint v0 = (n.x < 0.0 ? 1u : 0u) | (n.y < 0.0 ? 2u : 0u) | (n.z < 0.0 ? 4u : 0u);
    float nearest = dot(n, corner(v0));
    float farthest = dot(n, corner(v0 ^ 7u));

    uint i = uint(gl_VertexIndex);
    vec3 p;
    if (plane < nearest || plane > farthest) {
        p = vec3(0.0); // no polygon: all six vertices coincide
    } else if ((i & 1u) == 0u) {
        p = cut_path(n, plane, i >> 1u, v0);
    } else {
        // Dashed edges: v1-v5 (from a, along b), v2-v6 (from b, along c), v3-v4 (from c, along a).
        uint path = i >> 1u;
        uint from_bit = 1u << path;
        uint along = path == 2u ? 1u : from_bit << 1u;
        if (!cut(n, plane, v0 ^ from_bit, v0 ^ from_bit ^ along, p)) {
            p = cut_path(n, plane, path, v0);
        }
    }
    world = p;
#ifdef LIGHT_PASS
    gl_Position = frame.light_clip_from_world * vec4(p, 1.0);
#else
    ray = ray_from_origin(p);
    gl_Position = frame.clip_from_world * vec4(p, 1.0);
#endif
}
#endif

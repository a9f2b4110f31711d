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

//
// Without a host depth each plane is drawn in two parts (docs/MODEL.md, "Interior samples";
// render/slicing/passes.rs). The interior variants draw its interior: where the samples before
// and after along the eye's ray lie inside the box too. A ray's samples there stand for exactly
// one spacing each, so their fragments need no exact clipping. Where the next plane's sample
// of a point p on plane k lies inside the box is itself an axis-aligned box: the box scaled
// about the eye by d_k / d_(k+1) (perspective; d the planes' depths from the eye along the
// axis), or moved back along the rays by the spacing (orthographic). So the interior is the
// plane's section of the intersection of three boxes, shrunk by the proxy margin so that no
// pixel outside it is rasterised. The ring variants draw the rest, exactly clipped: instance
// 6 k + j is piece j of plane k's ring, the proxy box less the interior box (shrunk once more,
// so that the ring overlaps the interior), cut into six boxes.

//! variant view VIEW_PASS
//! variant light LIGHT_PASS
//! variant stack STACK_PASS
//! variant view_interior VIEW_PASS INTERIOR
//! variant stack_interior STACK_PASS INTERIOR
//! variant view_ring VIEW_PASS RING
//! variant stack_ring STACK_PASS RING

#include "../common/frame.glsl"

layout(location = 0) out vec3 world;
#if defined(INTERIOR)
// From the vertex to the next plane's sample along its ray: affine in `world` too (the ray's
// depth along the axis is the plane's), so it is the fragment's step to its next sample.
layout(location = 1) out vec3 stride;
#elif !defined(LIGHT_PASS)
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

// The box whose sections are drawn, [box_lo, box_hi]. The proxy is the volume's box grown by a
// small fraction of a pixel (`background.w`) so that rasterisation, which snaps polygon edges
// to sub-pixel precision, never drops a pixel whose ray is inside the true box; the fragment
// shader gives the margin's fragments zero weight. An interior box is shrunk by as much.
vec3 box_lo;
vec3 box_hi;

// Corner `bits` of the box: box_hi on axis a where bit a is set, else box_lo.
vec3 corner(uint bits) {
    return vec3((bits & 1u) != 0u ? box_hi.x : box_lo.x,
                (bits & 2u) != 0u ? box_hi.y : box_lo.y,
                (bits & 4u) != 0u ? box_hi.z : box_lo.z);
}

#if defined(INTERIOR) || defined(RING)
// Makes [box_lo, box_hi] the interior box of the plane at depth `depth` from the eye along the
// axis, planes `spacing` apart; empty where the eye is within a spacing of the plane, or the
// box is not wholly beyond the near plane (samples clipped by it are never interior).
void enter_interior(float depth, float spacing) {
    vec3 h = frame.half_extent.xyz;
    vec3 eye = frame.eye.xyz;
    // Perspective: the boxes where the samples before and after fall inside, scaled about
    // the eye by depth / (depth -+ spacing): each corner c moves by (c - eye) times that less
    // 1, which keeps its precision for a far eye (where the factor itself rounds to 1).
    float before = spacing / (depth - spacing);
    float after = -spacing / (depth + spacing);
    vec3 perspective_lo = max(-h, max(-h + (-h - eye) * before, -h + (-h - eye) * after));
    vec3 perspective_hi = min(h, min(h + (h - eye) * before, h + (h - eye) * after));
    // Orthographic: the box moved by one step along the rays either way.
    vec3 along_view = frame.view_forward.xyz;
    vec3 step = abs(along_view) * (spacing / abs(dot(along_view, frame.forward.xyz)));
    bool perspective = frame.eye.w > 0.5;
    float shrink = frame.background.w + 1.0e-5 * max(max(h.x, h.y), h.z);
    box_lo = (perspective ? perspective_lo : step - h) + shrink;
    box_hi = (perspective ? perspective_hi : h - step) - shrink;
    bool beyond_near = true;
    for (uint bits = 0u; bits < 8u; bits++) {
        vec3 c = vec3((bits & 1u) != 0u ? h.x : -h.x, (bits & 2u) != 0u ? h.y : -h.y,
                      (bits & 4u) != 0u ? h.z : -h.z);
        vec4 near = frame.near_plane;
        beyond_near = beyond_near && dot(near.xyz, c) + near.w > 1.0e-5 * (1.0 + abs(near.w));
    }
    bool valid = beyond_near && (!perspective || abs(depth) > spacing * (1.0 + 1.0e-5))
                 && all(lessThan(box_lo, box_hi));
    box_hi = valid ? box_hi : box_lo - 1.0;
}
#endif

#ifdef INTERIOR
// The step from box-space point p to the next plane's sample along its ray, planes `spacing`
// apart along the axis.
vec3 stride_at(vec3 p, float spacing) {
    vec3 r = ray_from_origin(p);
    return r * (spacing / abs(dot(r, frame.forward.xyz)));
}
#endif

// Planes per instance: a ring's six pieces, or one whole plane.
#ifdef RING
const uint PIECES = 6u;
#else
const uint PIECES = 1u;
#endif

// Makes [box_lo, box_hi] the box this variant draws a section of, for the plane at `depth` from
// the eye along the axis, planes `spacing` apart, and piece `piece` of a ring: the proxy (the
// box grown by `growth`), the interior, or a ring piece. Piece 2a (2a + 1) is the slab below
// (above) the inner box across axis a, within the inner box's range on the axes before a and
// the outer box's after it; without an interior, piece 0 is the whole proxy and the others are
// empty.
void enter_box(float depth, float spacing, float growth, uint piece) {
    vec3 outer_lo = -frame.half_extent.xyz - growth;
    vec3 outer_hi = frame.half_extent.xyz + growth;
    box_lo = outer_lo;
    box_hi = outer_hi;
#if defined(INTERIOR)
    enter_interior(depth, spacing);
#elif defined(RING)
    enter_interior(depth, spacing);
    vec3 inner_lo = box_lo + frame.background.w;
    vec3 inner_hi = box_hi - frame.background.w;
    bool interior = all(lessThan(inner_lo, inner_hi));
    vec3 index = vec3(0.0, 1.0, 2.0);
    float axis = float(piece / 2u);
    bool high = (piece & 1u) != 0u;
    bvec3 within = lessThan(index, vec3(axis));
    bvec3 across = equal(index, vec3(axis));
    vec3 lo = mix(mix(outer_lo, inner_lo, within), high ? inner_hi : outer_lo, across);
    vec3 hi = mix(mix(outer_hi, inner_hi, within), high ? outer_hi : inner_lo, across);
    // Each piece grown by the margin: neighbouring pieces overlap rather than meet along
    // edges that rasterisation may leave a crack between.
    float margin = frame.background.w;
    // Without an interior the first piece is the proxy grown as much, so that every plane's
    // ring covers the same grown box (the stencil's marks rely on a ray's planes covering it
    // consecutively).
    box_lo = interior ? lo - margin : outer_lo - margin;
    box_hi = interior ? hi + margin : (piece == 0u ? outer_hi + margin : outer_lo - margin);
#endif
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
    uint k = uint(gl_InstanceIndex) / PIECES;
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
    // The proxy is grown further by how far a ray runs sideways between two planes
    // (stack_layers.z), so that the plane before a grazing ray's entry reaches it
    // (shaders/slicing/slice.frag).
    enter_box(dot(along * axis - frame.eye.xyz, n), frame.forward.w,
              frame.background.w + frame.stack_layers.z, uint(gl_InstanceIndex) % PIECES);
    // The box's cross-section as a fan of four corners (vertices 4 and 5 repeat the last:
    // degenerate triangles, so both slicers draw 6-vertex fans); none where the plane misses
    // the box.
    uint v = min(uint(gl_VertexIndex), 3u);
    vec3 u_axis = frame.stack_u.xyz;
    vec3 v_axis = frame.stack_v.xyz;
    float u = dot((v == 1u || v == 2u) ? box_hi : box_lo, u_axis);
    float w = dot(v >= 2u ? box_hi : box_lo, v_axis);
    bool section = along >= dot(box_lo, axis) && along <= dot(box_hi, axis)
                   && all(lessThan(box_lo, box_hi));
    vec3 p = section ? along * axis + u * u_axis + w * v_axis : vec3(0.0);
    world = p;
#ifdef INTERIOR
    stride = stride_at(p, frame.forward.w);
#else
    ray = ray_from_origin(p);
#endif
    gl_Position = frame.clip_from_world * vec4(p, 1.0);
}
#else
void main() {
    uint count = frame.counts.x;
    uint k = uint(gl_InstanceIndex) / PIECES;
    uint reversed = count - 1u - k;
    uint slice = frame.counts.y != 0u ? reversed : k;
    // The plane from the box's side (half_extent.w, made in f64), its depth from the eye from
    // it: an eye 1e6 box units away puts depths at 1e6, where f32 resolves 0.06, three times
    // the spacing of 0.02.
    vec3 n = frame.forward.xyz;
    float plane = frame.half_extent.w + float(slice) * frame.forward.w;
    float depth = plane - dot(n, frame.eye.xyz);
    // The proxy is grown further where the slicer asks (stack_layers.z, slice3d's: half a
    // spacing along the most oblique ray), so that a ray crossing the box between two planes
    // meets the one nearest its stretch's middle (shaders/slicing/slice.frag).
    enter_box(depth, frame.forward.w, frame.background.w + frame.stack_layers.z,
              uint(gl_InstanceIndex) % PIECES);

    uint v0 = (n.x < 0.0 ? 1u : 0u) | (n.y < 0.0 ? 2u : 0u) | (n.z < 0.0 ? 4u : 0u);
    float nearest = dot(n, corner(v0));
    float farthest = dot(n, corner(v0 ^ 7u));

    uint i = uint(gl_VertexIndex);
    vec3 p;
    if (plane < nearest || plane > farthest || any(greaterThanEqual(box_lo, box_hi))) {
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
#ifdef INTERIOR
    stride = stride_at(p, frame.forward.w);
#else
    ray = ray_from_origin(p);
#endif
    gl_Position = frame.clip_from_world * vec4(p, 1.0);
#endif
}
#endif

#include "bindings.glsl"

// Per-frame parameters shared by the slicing passes, mirrored member for member by
// `render::slicing::FrameUniforms` (the reflection test compares them).
layout(set = 0, binding = BINDING_UNIFORMS, std140) uniform Frame {
    mat4 clip_from_world;
    vec4 eye;          // xyz: eye (box space); w: 1 for perspective, 0 for orthographic
    vec4 forward;      // xyz: view direction f; w: slice spacing along f (box units)
    vec4 half_extent;  // xyz: h, the box is [-h, h]; w: slice 0's plane, dot(f, p) = w
    vec4 background;   // rgb: unused (the host's target is the background); w: proxy-geometry
                       // margin (box units)
    vec4 params;       // x, y: s = clamp((texel - x) * y, 0, 1); z: 1 / opacity_unit; w: table size
    uvec4 counts;      // x: slice count; y: 1 if slices are drawn back to front; z: coverage
                       // value written by scalar (MIP/MinIP) passes
    vec4 shading;      // ka, kd, ks, shininess
    vec4 light;        // xyz: towards the light; w: 1 for that light, 0 for a headlight
    vec4 voxel;        // xyz: one voxel in texture space (1 / dims)
    vec4 spacing;      // xyz: twice the voxel spacing (central-difference denominators); w: the
                       // pre-integration table's segment length
    mat4 light_clip_from_world; // half-angle slicing: the light's view of the box
    vec4 light_dir;    // xyz: from the light into the scene (unit)
    vec4 light_color;  // rgb: the light's colour; w: the unshadowed (ambient) share
    vec4 view_forward; // xyz: the camera's view direction f (the slicing axis differs from it
                       // in half-angle slicing)
    mat4 box_from_clip;  // the inverse of clip_from_world, for the host's depth
    vec4 depth;          // x: 1 if the host's depth is bound; yz: 1 / the target's size
    vec4 start_plane;    // xyz: normal of the plane orthographic rays start on (through eye)
    // Object-aligned slicing (slice2d; forward.xyz is then +-the stack's axis):
    vec4 stack_u;        // xyz: the axis of a layer's texture u; w: the stack's layer count
    vec4 stack_v;        // xyz: the axis of a layer's texture v; w: 1 to correct opacity for
                         // the ray's length between slices, 0 to use the slice spacing
    vec4 stack_layers;   // x: layer coordinate of the first plane along the axis; y: layers
                         // from one plane to the next; z: how far sideways a ray runs from
                         // one plane to the next (box units), at most; w: the planes' shift
                         // along the axis from the slab centres (box units)
    vec4 near_plane;     // the view's near plane: dot(xyz, p) + w is p's distance from it,
                         // positive on the rasterised side
} frame;

#ifdef SHADOWS
layout(set = 0, binding = 5) uniform sampler2D light_buffer;
#endif

#include "depth.glsl"

// Where the ray origin + t dir through fragment `frag` (gl_FragCoord.xy) meets the host's
// opaque scene.
float opaque_distance(vec2 frag, vec3 origin, vec3 dir) {
    return opaque_distance_of(host_depth, frame.box_from_clip, frame.depth, frag, origin, dir);
}

// Where the ray origin + t dir crosses the view's near plane: nothing nearer is rasterised.
// Every ray of the view runs from the plane's near side to its far side.
float near_distance(vec3 origin, vec3 dir) {
    vec4 near = frame.near_plane;
    return -(dot(near.xyz, origin) + near.w) / max(dot(near.xyz, dir), 1.0e-30);
}

// docs/MODEL.md §1's texture coordinate (p + h) / 2h of box-space point p.
vec3 box_texture(vec3 p) {
    return p / (2.0 * frame.half_extent.xyz) + 0.5;
}

// Where box-space point p is sampled: `box_texture`, or for a bricked volume the pool's
// coordinate that samples the same voxels.
vec3 to_texture(vec3 p) {
    vec3 t = box_texture(p);
    bool resident;
    return BRICKED ? pool_coordinate(t, resident) : t;
}

// Whether box-space point p's brick is in the pool (always, for a single image): a sample
// elsewhere is another pass's, when the bricks are drawn in several passes.
bool resident_at(vec3 p) {
    bool resident = true;
    if (BRICKED) {
        pool_coordinate(box_texture(p), resident);
    }
    return resident;
}

// Where a precomputed gradient at box-space point p is sampled: `to_texture`, with a bricked
// volume's position held to the edge voxels' centres, where the single image's clamp-to-edge
// holds its gradient volume (a pool's halo holds the gradients of the voxels past the edge).
vec3 to_gradient_texture(vec3 p) {
    vec3 t = box_texture(p);
    vec3 half_voxel = 0.5 * frame.voxel.xyz;
    bool resident;
    return BRICKED ? pool_coordinate(clamp(t, half_voxel, 1.0 - half_voxel), resident) : t;
}

// One voxel in the coordinates `to_texture` gives: the central differences' step.
vec3 texture_voxel() {
    return BRICKED ? pool_texel() : frame.voxel.xyz;
}

// The normalised scalar s at texture coordinate t.
float scalar_at_texture(vec3 t) {
    return clamp((textureLod(volume, t, 0.0).r - frame.params.x) * frame.params.y, 0.0, 1.0);
}

// The normalised scalar s at box-space point p.
float scalar_at(vec3 p) {
    return scalar_at_texture(to_texture(p));
}

// The transfer function at s: rgb colour, a = optical depth of one opacity unit.
vec4 classify(float s) {
    float n = frame.params.w;
    return textureLod(transfer, (s * (n - 1.0) + 0.5) / n, 0.0);
}

#include "classified.glsl"

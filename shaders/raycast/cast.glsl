// What the pipeline composites, fixed when it is built (`SharedBindings::fragment_constants`):
// 0 emission-absorption, 1 x-ray, 2 MIP, 3 MinIP. No branch in these shaders tests a uniform
// alone (docs/PERFORMANCE.md, "Uniform branches"): per-frame flags select between values.
layout(constant_id = 0) const uint MODE = 0u;

#include "../common/bindings.glsl"

// Per-frame parameters of the ray casters, mirrored member for member by
// `render::raycast::CastUniforms` (the reflection test compares them).
layout(set = 0, binding = BINDING_UNIFORMS, std140) uniform Cast {
    vec4 eye;          // xyz: eye (box space); w: 1 perspective, 0 orthographic
    vec4 right;        // xyz: the ray's change from the image's centre to its right edge
    vec4 up;           // xyz: the same to its top edge
    vec4 forward;      // xyz: the central ray's direction (perspective: not unit); w: step
    vec4 half_extent;  // xyz: h; w: early-termination opacity (1: off)
    vec4 near_box;     // xyz: where the central ray crosses the plane through the box's centre
                       // (across `forward`); w: 1 if ray starts are jittered
    vec4 params;       // x, y: s = clamp((texel - x) * y, 0, 1); z: 1 / opacity_unit; w: table size
    vec4 shading;      // ka, kd, ks, shininess
    vec4 light;        // xyz: towards the light; w: 1 for that light, 0 for a headlight
    vec4 voxel;        // xyz: one voxel in texture space (1 / dims); w: brick size in voxels
    vec4 spacing;      // xyz: twice the voxel spacing (central-difference denominators); w: the
                       // pre-integration table's segment length
    uvec4 counts;      // x: unused; y: jitter seed; zw: image size
    uvec4 bricks;      // xyz: brick grid
    mat4 clip_from_world;
    mat4 box_from_clip;  // its inverse, for the host's depth
    vec4 depth;          // x: 1 if the host's depth is bound; yz: 1 / the target's size
} rc;

#ifdef SKIPPING
layout(set = 0, binding = 3, std430) readonly buffer Distances { uint brick_distance[]; };
#endif

#include "../common/depth.glsl"

// Where the ray origin + t dir through fragment `frag` (gl_FragCoord.xy) meets the host's
// opaque scene.
float opaque_distance(vec2 frag, vec3 origin, vec3 dir) {
    return opaque_distance_of(host_depth, rc.box_from_clip, rc.depth, frag, origin, dir);
}

float scalar_at_texture(vec3 t) {
    return clamp((textureLod(volume, t, 0.0).r - rc.params.x) * rc.params.y, 0.0, 1.0);
}

// Where box-space point p is sampled: docs/MODEL.md §1's texture coordinate (p + h) / 2h, or
// for a bricked volume the pool's coordinate that samples the same voxels; `resident` false
// where p's brick is not in the pool (its samples are another pass's).
vec3 to_texture_resident(vec3 p, out bool resident) {
    vec3 t = p / (2.0 * rc.half_extent.xyz) + 0.5;
    resident = true;
    return BRICKED ? pool_coordinate(t, resident) : t;
}

vec3 to_texture(vec3 p) {
    bool resident;
    return to_texture_resident(p, resident);
}

// Where a precomputed gradient at box-space point p is sampled: `to_texture`, with a bricked
// volume's position held to the edge voxels' centres, where the single image's clamp-to-edge
// holds its gradient volume (a pool's halo holds the gradients of the voxels past the edge).
vec3 to_gradient_texture(vec3 p) {
    vec3 t = p / (2.0 * rc.half_extent.xyz) + 0.5;
    vec3 half_voxel = 0.5 * rc.voxel.xyz;
    bool resident;
    return BRICKED ? pool_coordinate(clamp(t, half_voxel, 1.0 - half_voxel), resident) : t;
}

// One voxel in the coordinates `to_texture` gives: the central differences' step.
vec3 texture_voxel() {
    return BRICKED ? pool_texel() : rc.voxel.xyz;
}

vec4 classify(float s) {
    float n = rc.params.w;
    return textureLod(transfer, (s * (n - 1.0) + 0.5) / n, 0.0);
}

// The ray through pixel centre `pixel` (gl_FragCoord.xy): `render::ViewRays`, which for a
// scene camera is docs/MODEL.md §4 exactly.
// The ray's change from the image's centre to pixel centre `pixel`.
vec3 pixel_offset(vec2 pixel) {
    vec2 size = vec2(rc.counts.zw);
    float x = 2.0 * pixel.x / size.x - 1.0;
    float y = 1.0 - 2.0 * pixel.y / size.y;
    return x * rc.right.xyz + y * rc.up.xyz;
}

void camera_ray(vec2 pixel, out vec3 origin, out vec3 dir) {
    vec3 offset = pixel_offset(pixel);
    bool perspective = rc.eye.w > 0.5;
    vec3 eye = rc.eye.xyz;
    vec3 beside_eye = eye + offset;
    vec3 through_pixel = normalize(rc.forward.xyz + offset);
    vec3 forward = rc.forward.xyz;
    origin = perspective ? eye : beside_eye;
    dir = perspective ? through_pixel : forward;
}

// camera_ray's ray from a point beside the box rather than the eye: `near_box` on the central
// ray, moved as the pixel's ray is, at the same parameter along `forward + offset`; `t_eye` is
// where the eye lies along it (negative). An eye 1e6 box units away holds its position to 0.06
// in f32, and so did every sample marched from it; from here they keep the box's own precision.
void camera_ray_near_box(vec2 pixel, out vec3 origin, out vec3 dir, out float t_eye) {
    vec3 offset = pixel_offset(pixel);
    bool perspective = rc.eye.w > 0.5;
    vec3 forward = rc.forward.xyz;
    // The central ray's parameter at `near_box` (perspective: along the unnormalised forward).
    float along = dot(rc.near_box.xyz - rc.eye.xyz, forward) / dot(forward, forward);
    vec3 through_pixel = forward + offset;
    float through_length = length(through_pixel);
    origin = rc.near_box.xyz + (perspective ? along : 1.0) * offset;
    dir = perspective ? through_pixel / through_length : forward;
    t_eye = perspective ? -along * through_length : -along;
}

// A reproducible value in [0, 1) per pixel and seed (PCG hash).
float jitter_of(uvec2 pixel, uint seed) {
    uint v = pixel.x * 1973u + pixel.y * 9277u + seed * 26699u;
    v = v * 747796405u + 2891336453u;
    v = ((v >> ((v >> 28u) + 4u)) ^ v) * 277803737u;
    v = (v >> 22u) ^ v;
    return float(v >> 8u) / 16777216.0;
}

#include "../common/classified.glsl"

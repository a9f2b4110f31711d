#version 460
// Single-pass ray casting: one fragment per pixel, ray-box intersection here, the eye as the
// start for a camera inside the box, front-to-back accumulation in registers.
//! variant plain PLAIN
//! variant shaded SHADING
//! variant shaded_gradients SHADING GRADIENT_VOLUME
//! variant skip SKIPPING
//! variant skip_shaded SKIPPING SHADING
//! variant skip_shaded_gradients SKIPPING SHADING GRADIENT_VOLUME

// This caster binds the step table (march.glsl).
#define STEP_TABLE_BOUND

#include "cast.glsl"
#include "../common/optics.glsl"
#include "../common/shading.glsl"
#include "march.glsl"

layout(location = 0) out vec4 color;

void main() {
    vec3 origin;
    vec3 dir;
    float t_eye;
    camera_ray_near_box(region_pixel(gl_FragCoord.xy), origin, dir, t_eye);
    vec2 range = box_range_from(origin, dir, rc.half_extent.xyz, t_eye);
    // The ray stops at the host's opaque scene.
    range.y = min(range.y, opaque_distance(gl_FragCoord.xy, origin, dir));
    if (range.x >= range.y) {
        color = vec4(0.0); // nothing over the target
        return;
    }
    float jittered = 1.0 - jitter_of(uvec2(region_pixel(gl_FragCoord.xy)), rc.counts.y);
    float j = rc.near_box.w > 0.5 ? jittered : 1.0;
    color = resolve_pixel(origin, dir, range.x, range.y, j);
}

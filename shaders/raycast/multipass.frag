#version 460
// The passes of multi-pass ray casting (Krüger & Westermann), one variant each:
// - entry: the box's front faces write where rays enter;
// - rays: its back faces write each ray's direction and length (the ray texture) and start;
// - march: M steps of every live ray, composited front to back by blending;
// - check: marks rays that are opaque enough or have left the box in the depth buffer, so
//   the next march pass skips them by the early depth test;
// - resolve: the accumulated (C, 1 - T), blended over (x-ray: multiplied into) the target.
//! variant entry ENTRY
//! variant rays RAYS
//! variant march MARCH
//! variant march_shaded MARCH SHADING
//! variant march_shaded_gradients MARCH SHADING GRADIENT_VOLUME
//! variant check CHECK
//! variant resolve RESOLVE

#include "cast.glsl"
#include "../common/optics.glsl"
#include "../common/shading.glsl"
#include "march.glsl"

layout(set = 0, binding = 5) uniform sampler2D entry_texture;
layout(set = 0, binding = 6) uniform sampler2D ray_texture;
layout(set = 0, binding = 7) uniform sampler2D start_texture;
layout(set = 0, binding = 8) uniform sampler2D accumulated;

layout(push_constant) uniform Push {
    uint pass_index;
    uint steps_per_pass;
} push;

#if defined(ENTRY) || defined(RAYS)
layout(location = 0) in vec3 world;
layout(location = 1) flat in vec3 normal;
#endif

#ifdef MARCH
layout(early_fragment_tests) in;
#endif

layout(location = 0) out vec4 color;
#ifdef RAYS
layout(location = 1) out vec4 start_out;
#endif

// The view direction at box-space point p: from the eye, or the view direction itself.
vec3 view_direction(vec3 p) {
    vec3 from_eye = p - rc.eye.xyz;
    vec3 forward = rc.forward.xyz;
    return rc.eye.w > 0.5 ? from_eye : forward;
}

void main() {
    ivec2 pixel = ivec2(region_pixel(gl_FragCoord.xy));
#if defined(ENTRY)
    if (dot(normal, view_direction(world)) >= 0.0) {
        discard; // a back face
    }
    color = vec4(world, 1.0);
#elif defined(RAYS)
    if (dot(normal, view_direction(world)) < 0.0) {
        discard; // a front face
    }
    vec4 entry = texelFetch(entry_texture, pixel, 0);
    vec3 start = entry.xyz;
    if (entry.w < 0.5) {
        // No front face in front of the eye: the camera is inside the box.
        vec3 dir;
        camera_ray(region_pixel(gl_FragCoord.xy), start, dir);
    }
    vec3 span = world - start;
    float len = length(span);
    vec3 dir = len > 0.0 ? span / len : normalize(rc.forward.xyz);
    // The ray stops at the host's opaque scene.
    len = clamp(opaque_distance(gl_FragCoord.xy, start, dir), 0.0, len);
    color = vec4(dir, len);
    start_out = vec4(start, 1.0);
#elif defined(MARCH)
    vec4 ray = texelFetch(ray_texture, pixel, 0);
    float step = rc.forward.w;
    float span = float(push.steps_per_pass) * step;
    float t0 = float(push.pass_index) * span;
    float t1 = min(t0 + span, ray.w);
    if (t0 >= t1) {
        discard;
    }
    vec3 origin = texelFetch(start_texture, pixel, 0).xyz;
    bool xray = is_xray();
    vec4 ca = march_emission(origin, ray.xyz, t0, t1, 1.0, xray);
    color = xray ? vec4(0.0, 0.0, 0.0, ca.a) : ca;
#elif defined(CHECK)
    float alpha = texelFetch(accumulated, pixel, 0).a;
    float len = texelFetch(ray_texture, pixel, 0).w;
    float reached = float(push.pass_index + 1u) * float(push.steps_per_pass) * rc.forward.w;
    if (alpha < rc.half_extent.w && reached < len) {
        discard; // still marching
    }
    color = vec4(0.0);
#else
    color = texelFetch(accumulated, pixel, 0);
#endif
}

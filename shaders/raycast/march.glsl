#include "../common/preintegrated.glsl"

// Marching one ray through [t0, t1]: segment k spans [B(k), B(k + 1)] with B(0) = t0 and
// B(k) = t0 + (k - 1 + j) step (j in (0, 1] the jitter), clipped at t1, so the segments cover
// the span exactly; each is sampled at its midpoint with the opacity of its own length.

// The sample's shaded colour: docs/MODEL.md §5 with the gradient on the fly or from the gradient volume.
vec3 shade(vec3 c, vec3 t, vec3 towards_eye) {
#ifdef SHADING
#ifdef GRADIENT_VOLUME
    vec3 g = textureLod(gradients, t, 0.0).xyz;
#else
    vec3 g = central_gradient(t, texture_voxel(), rc.spacing.xyz);
#endif
    vec3 light = rc.light.xyz;
    vec3 l = rc.light.w > 0.5 ? light : towards_eye;
    return blinn_phong(c, g, l, towards_eye, rc.shading);
#else
    return c;
#endif
}

// Whether MODE is x-ray, as a switch: the reflection the tests use (spirq) evaluates no
// comparison of specialization constants.
bool is_xray() {
    switch (MODE) {
    case 1u:
        return true;
    default:
        return false;
    }
}

// The premultiplied colour c of opacity alpha at texture coordinate t, shaded.
vec3 shade_segment(vec3 c, float alpha, vec3 t, vec3 towards_eye) {
#ifdef SHADING
    return shade_premultiplied(c, alpha, shade(vec3(1.0), t, towards_eye),
                               shade(vec3(0.0), t, towards_eye));
#else
    return c;
#endif
}

#ifdef STEP_TABLE_BOUND
// The step table (docs/MODEL.md §2, "The step table"; `transfer::step_table`), chosen when the
// pipeline is built: the transfer table with the opacity of one step in place of the optical
// depth. The transfer table stands in for it where the pipeline does not use it.
layout(constant_id = 4) const bool STEP_TABLE = false;
layout(set = 0, binding = 13) uniform sampler1D step_table;

// The step table's entry at s: rgb colour, the opacity of one step.
vec4 one_step_of(float s) {
    float n = rc.params.w;
    return textureLod(step_table, (s * (n - 1.0) + 0.5) / n, 0.0);
}
#else
const bool STEP_TABLE = false;
#endif

float boundary(uint k, float t0, float t1, float step, float j) {
    return k == 0u ? t0 : min(t0 + (float(k) - 1.0 + j) * step, t1);
}

#ifdef SKIPPING
// Set in a visible brick's distance (skipping.rs VISIBLE).
const uint VISIBLE_BRICK = 65536u;

// What `brick_exit` needs of a ray, computed once for its march.
struct BrickRay {
    vec3 origin;
    vec3 inv_dir;           // 1 / dir, a zero component taken as 1e-30
    vec3 brick_extent;      // one brick in box units
    vec3 inv_brick_extent;
};

BrickRay brick_ray(vec3 origin, vec3 dir) {
    vec3 extent = 2.0 * rc.half_extent.xyz * rc.voxel.w * rc.voxel.xyz;
    return BrickRay(origin, 1.0 / mix(dir, vec3(1.0e-30), equal(dir, vec3(0.0))), extent,
                    1.0 / extent);
}

// Where the ray leaves the cube of bricks of one kind around point p's brick: 2d - 1 bricks on
// a side for a brick at distance d from the nearest of the other kind (skipping.rs), all empty
// or all visible as that brick is.
float brick_exit(BrickRay ray, vec3 p, out bool visible) {
    uvec3 grid = rc.bricks.xyz;
    vec3 h = rc.half_extent.xyz;
    uvec3 brick = min(uvec3(max((p + h) * ray.inv_brick_extent, 0.0)), grid - 1u);
    uint packed_distance = brick_distance[brick.x + grid.x * (brick.y + grid.y * brick.z)];
    visible = packed_distance >= VISIBLE_BRICK;
    uvec3 reach = uvec3(max(packed_distance & (VISIBLE_BRICK - 1u), 1u) - 1u);
    vec3 lo = min(vec3(brick - min(brick, reach)) * ray.brick_extent - h, h);
    vec3 hi = min(vec3(min(brick + reach + 1u, grid)) * ray.brick_extent - h, h);
    vec3 far_side = max((lo - ray.origin) * ray.inv_dir, (hi - ray.origin) * ray.inv_dir);
    return min(min(far_side.x, far_side.y), far_side.z);
}
#endif

// What a front-to-back march has gathered: colour, opacity, whether it is opaque enough to
// stop (early termination), and the scalar at the front of the next segment
// (pre-integration). Opacity is kept rather than transmittance: `1 - T` of a nearly
// transparent ray would keep only what f32 resolves next to 1 (2e-5 of absolute error after
// 400 steps of a = 1e-6 is 1.4 % of its opacity), where `A += (1 - A) alpha` keeps its relative
// accuracy, as the slicers' blending does.
struct Gathered {
    vec3 colour;
    float opacity;
    bool opaque;
    float front;
};

// Composites the segment [start, end] of the ray, sampled at its midpoint, onto `g`.
// `one_step`: the segment is one step long, its opacity comes from the step table (a constant
// at each call, so the `exp` is compiled out where it is true).
void composite_segment(inout Gathered g, vec3 origin, vec3 dir, vec2 segment, bool one_step,
                       bool xray) {
    float start = segment.x;
    float end = segment.y;
    bool resident;
    vec3 middle = origin + 0.5 * (start + end) * dir;
    vec3 t = to_texture_resident(middle, resident);
    if (!resident) {
        return; // another pass's brick (several passes over groups of bricks)
    }
#ifdef GRADIENT_VOLUME
    vec3 gradient_t = to_gradient_texture(middle);
#else
    vec3 gradient_t = t;
#endif
    vec3 c;
    float alpha;
    if (PREINTEGRATED) {
        float back = scalar_at_texture(to_texture(origin + end * dir));
        vec4 pre = preintegrated_segment(g.front, back, end - start, rc.spacing.w);
        g.front = back;
        c = pre.rgb;
        alpha = pre.a;
    } else {
#ifdef STEP_TABLE_BOUND
        if (one_step) {
            vec4 entry = one_step_of(scalar_at_texture(t));
            alpha = entry.a;
            c = alpha * entry.rgb;
        } else
#endif
        {
            vec4 tf = transfer_of(scalar_at_texture(t), t);
            alpha = opacity_of_depth(tf.a * (end - start) * rc.params.z);
            c = alpha * tf.rgb;
        }
    }
    if (alpha > 0.0) {
        if (!xray) {
            g.colour += (1.0 - g.opacity) * shade_segment(c, alpha, gradient_t, -dir);
        }
        g.opacity += (1.0 - g.opacity) * alpha;
        g.opaque = g.opacity >= rc.half_extent.w;
    }
}

// Front-to-back emission-absorption (mode 0) or attenuation only (mode 1): (C, 1 - T). With the
// step table, the first segment (a jittered part of a step) and the last (cut at the exit) are
// composited exactly on either side of the loop, and every segment in it is one step long.
vec4 march_emission(vec3 origin, vec3 dir, float t0, float t1, float j, bool xray) {
    float step = rc.forward.w;
    // Pre-integration reads the scalar at each segment's ends: the back of one is the front
    // of the next.
    float front = PREINTEGRATED ? scalar_at_texture(to_texture(origin + t0 * dir)) : 0.0;
    Gathered g = Gathered(vec3(0.0), 0.0, false, front);
    uint k = 0u;
    float start = t0;
    if (STEP_TABLE) {
        float end = boundary(1u, t0, t1, step, j);
        composite_segment(g, origin, dir, vec2(start, end), false, xray);
        k = 1u;
        start = end;
    }
    // The loop's segments: up to the exit, or with the step table those that end before it.
    float loop_end = STEP_TABLE ? t1 - step : t1;
#ifdef SKIPPING
    BrickRay bricks = brick_ray(origin, dir);
    // Where the visible bricks around the last looked-up midpoint end: the segments whose
    // midpoints lie before it are in them, so the grid is read once per cube crossed, not
    // once per sample.
    float brick_end = -1.0;
#endif
    // Termination ends the loop through its condition rather than a `break` in the
    // compositing branch: one exit, which lavapipe runs faster (1.05x on the head, 1.06x on
    // the foot).
    while (start < loop_end && !g.opaque) {
        float end = boundary(k + 1u, t0, t1, step, j);
#ifdef SKIPPING
        float middle = 0.5 * (start + end);
        if (middle >= brick_end) {
            bool visible;
            float exit_t = brick_exit(bricks, origin + middle * dir, visible);
            if (!visible) {
                // Every sample in empty bricks contributes nothing: resume at the first
                // segment whose midpoint lies beyond them (a hair early, never late).
                float m = (exit_t - 1.0e-6 - t0) / step + 0.5 - j;
                uint next = max(k + 1u, uint(max(ceil(m), 0.0)));
                k = next;
                start = boundary(k, t0, t1, step, j);
                if (PREINTEGRATED) {
                    g.front = scalar_at_texture(to_texture(origin + start * dir));
                }
                continue;
            }
            brick_end = exit_t;
        }
#endif
        composite_segment(g, origin, dir, vec2(start, end), STEP_TABLE, xray);
        k += 1u;
        start = end;
    }
    if (STEP_TABLE && start < t1 && !g.opaque) {
        composite_segment(g, origin, dir, vec2(start, t1), false, xray);
    }
    return vec4(g.colour, g.opacity);
}

// The extremum of s over the span, sampled at every segment's ends and midpoint.
float march_extremum(vec3 origin, vec3 dir, float t0, float t1, float j, bool maximum) {
    float step = rc.forward.w;
    float best = scalar_at_texture(to_texture(origin + t0 * dir));
    uint k = 0u;
    float start = t0;
    while (start < t1) {
        float end = boundary(k + 1u, t0, t1, step, j);
        float a = scalar_at_texture(to_texture(origin + 0.5 * (start + end) * dir));
        float b = scalar_at_texture(to_texture(origin + end * dir));
        best = maximum ? max(best, max(a, b)) : min(best, min(a, b));
        k += 1u;
        start = end;
    }
    return best;
}

// docs/MODEL.md §3's pixel for `MODE`, from the ray's span, premultiplied for compositing over
// the target: (C, 1 - T), x-ray (0, 1 - T) to multiply it, MIP/MinIP (A_m c, A_m).
vec4 resolve_pixel(vec3 origin, vec3 dir, float t0, float t1, float j) {
    switch (MODE) {
    case 2u:
    case 3u: {
        float s = march_extremum(origin, dir, t0, t1, j, MODE == 2u);
        vec4 tf = classify(s);
        float a = 1.0 - exp(-tf.a);
        return vec4(a * tf.rgb, a);
    }
    default: {
        return march_emission(origin, dir, t0, t1, j, is_xray());
    }
    }
}

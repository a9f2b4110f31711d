#version 460
// One slice fragment: reconstruct, classify after interpolation (docs/MODEL.md §3), and correct the
// opacity for the length of ray this sample stands for. That length is the slice spacing
// divided by the cosine between the fragment's ray and the view direction, and it is clipped
// to the box: the first sample inside the box along a ray covers from the ray's entry (or the
// eye), the last up to its exit, so a constant volume integrates exactly.
//
// The stack_ variants are object-aligned slicing's (docs/MODEL.md §4): the sample is read from
// a slice stack, a 2D array whose layers are the volume's slices across the planes' axis,
// bilinearly within a layer and, for a plane between two layers, the two layers' samples
// interpolated (stack_layers.y below 1). Its ray length between planes grows as 1 / cos of the
// ray's angle to the axis; stack_v.w = 0 leaves that correction out.
//! variant emission EMISSION
//! variant emission_shaded EMISSION SHADING
//! variant emission_shaded_gradients EMISSION SHADING GRADIENT_VOLUME
//! variant shadowed EMISSION SHADOWS
//! variant shadowed_shaded EMISSION SHADOWS SHADING
//! variant shadowed_shaded_gradients EMISSION SHADOWS SHADING GRADIENT_VOLUME
//! variant light LIGHT_PASS
//! variant scalar SCALAR
//! variant stack_emission EMISSION STACKS
//! variant stack_emission_shaded EMISSION SHADING STACKS
//! variant stack_emission_shaded_gradients EMISSION SHADING GRADIENT_VOLUME STACKS
//! variant stack_scalar SCALAR STACKS
//
// The interior_ variants shade the fragments of a plane's interior (shaders/slicing/slice.vert,
// docs/MODEL.md, "Interior samples"): both neighbouring samples along the ray are inside the
// box, so the sample stands for exactly one spacing, and its step to the next sample comes
// interpolated.
//! variant interior_emission EMISSION INTERIOR
//! variant interior_emission_shaded EMISSION SHADING INTERIOR
//! variant interior_emission_shaded_gradients EMISSION SHADING GRADIENT_VOLUME INTERIOR
//! variant interior_scalar SCALAR INTERIOR
//! variant stack_interior_emission EMISSION STACKS INTERIOR
//! variant stack_interior_emission_shaded EMISSION SHADING STACKS INTERIOR
//! variant stack_interior_emission_shaded_gradients EMISSION SHADING GRADIENT_VOLUME STACKS INTERIOR
//! variant stack_interior_scalar SCALAR STACKS INTERIOR

#include "../common/frame.glsl"
#include "../common/optics.glsl"
#include "../common/shading.glsl"
#include "../common/preintegrated.glsl"

// The compositing mode (`SharedBindings::fragment_constants`): the extremum pass takes the
// minimum of its samples for MinIP (3), the maximum otherwise.
layout(constant_id = 0) const uint MODE = 0u;

layout(location = 0) in vec3 world;
#if defined(INTERIOR)
layout(location = 1) in vec3 stride; // from `world` to the next sample along the ray
#elif !defined(LIGHT_PASS)
layout(location = 1) in vec3 ray; // from the ray's origin to `world` (shaders/slicing/slice.vert)
#endif
#if !defined(INTERIOR)
// Where a plane's interior was drawn, the stencil test (early, before this shader) passes the
// exactly clipped fragment by (passes.rs).
layout(early_fragment_tests) in;
#endif
layout(location = 0) out vec4 color;

#ifdef STACKS
layout(location = 2) flat in float layer;
// The frame's stack (the one across the planes' axis): scalars, or classified voxels under
// pre-interpolative classification.
layout(set = 0, binding = 12) uniform sampler2DArray stack;

// The stack's texel at layer coordinate l and in-plane texture coordinate uv: bilinear in the
// layers on either side, and linear between them (one layer where l is whole). Layers clamp
// at the stack's ends, as the 3D texture clamps to its edge.
vec4 stack_texel(float l, vec2 uv) {
    float below = floor(l);
    vec4 lower = textureLod(stack, vec3(uv, below), 0.0);
    float weight = l - below;
    if (weight == 0.0) {
        return lower;
    }
    return mix(lower, textureLod(stack, vec3(uv, below + 1.0), 0.0), weight);
}

// A layer's texture coordinate of texture coordinate t.
vec2 stack_uv(vec3 t) {
    return vec2(dot(t, frame.stack_u.xyz), dot(t, frame.stack_v.xyz));
}

// The stack's texel at box-space point p.
vec4 stack_at(vec3 p) {
    vec3 t = box_texture(p);
    float l = dot(t, abs(frame.forward.xyz)) * frame.stack_u.w - 0.5;
    return stack_texel(l, stack_uv(t));
}

// The normalised scalar s of a scalar stack's texel.
float stack_scalar(vec4 texel) {
    return clamp((texel.r - frame.params.x) * frame.params.y, 0.0, 1.0);
}
#endif

// The normalised scalar s at box-space point p, from the slicer's own source.
float sample_scalar(vec3 p) {
#ifdef STACKS
    return stack_scalar(stack_at(p));
#else
    return scalar_at(p);
#endif
}

vec3 gradient_at(vec3 t) {
#ifdef GRADIENT_VOLUME
    return textureLod(gradients, t, 0.0).xyz;
#else
    return central_gradient(t, texture_voxel(), frame.spacing.xyz);
#endif
}

#if defined(SHADOWS)
// The light that reaches p: the light buffer holds what passed the earlier slices, whose
// stretches of the light's ray end half-way to this one (or at the box's entry); the rest of
// the way, this sample's own half-stretch, attenuates with its own extinction.
vec3 light_arriving(vec3 p, float depth_per_unit) {
    vec4 light_clip = frame.light_clip_from_world * vec4(p, 1.0);
    vec3 li = textureLod(light_buffer, light_clip.xy / light_clip.w * 0.5 + 0.5, 0.0).rgb;
    vec3 dir = frame.light_dir.xyz;
    float t_sample = 4.0;
    vec2 range = box_range(p - t_sample * dir, dir, frame.half_extent.xyz);
    float spacing = frame.forward.w / max(abs(dot(dir, frame.forward.xyz)), 1.0e-6);
    float before = (t_sample - spacing < range.x) ? t_sample - range.x : 0.5 * spacing;
    return li * exp(-depth_per_unit * max(before, 0.0) * frame.params.z);
}
#endif

// The sample's colour: shaded (docs/MODEL.md §5) and lit through the light buffer (docs/MODEL.md §6) as the
// scene asks; `depth_per_unit` is the transfer function's optical depth at the sample.
vec3 shade(vec3 c, vec3 p, vec3 towards_eye, float depth_per_unit) {
#ifdef GRADIENT_VOLUME
    vec3 t = to_gradient_texture(p);
#else
    vec3 t = to_texture(p);
#endif
#if defined(SHADOWS)
    vec3 li = light_arriving(p, depth_per_unit);
#if defined(SHADING)
    return blinn_phong_lit(c, gradient_at(t), -frame.light_dir.xyz, towards_eye,
                           frame.shading, li, frame.light_color.w);
#else
    return c * (frame.light_color.w + li);
#endif
#elif defined(SHADING)
    vec3 light = frame.light.xyz;
    vec3 l = frame.light.w > 0.5 ? light : towards_eye;
    return blinn_phong(c, gradient_at(t), l, towards_eye, frame.shading);
#else
    return c;
#endif
}

// What a sample's fragment needs of its stretch of ray besides its own point and direction.
struct Stretch {
    float span;    // the ray's length it stands for (the spacing's when uncorrected)
    float front;   // pre-integration: the scalar at the segment's front (the sample, or the entry)
    vec3 back;     // the segment's back: the next sample, or the exit
    float segment; // the segment's length, scaled as `span`
    vec3 middle;   // the segment's midpoint, where pre-integration shades
    vec3 second;   // MIP/MinIP: the stretch's far end
};

// The fragment's output for sample s (texel: the stack's, classified under pre) at `at` on a
// ray along `dir`, standing for `stretch`.
vec4 sample_output(float s, vec4 texel, vec3 at, vec3 dir, Stretch stretch) {
#if defined(SCALAR)
    // The extremum over the stretch, sampled at the plane and at the stretch's far end (the
    // ray's exit for its last sample): with the next plane's sample, the ends and midpoint of
    // every spacing, as the ray caster samples its segments; a ray's first sample comes with
    // the entry's scalar folded in (docs/MODEL.md §3).
    float s_second = sample_scalar(stretch.second);
    float extremum = MODE == 3u ? min(s, s_second) : max(s, s_second);
    return vec4(extremum, extremum, extremum, float(frame.counts.z));
#else
#if defined(EMISSION) && !defined(SHADOWS)
    if (PREINTEGRATED) {
        vec4 segment = preintegrated_segment(stretch.front, sample_scalar(stretch.back),
                                             stretch.segment, frame.spacing.w);
        vec3 lit = shade(vec3(1.0), stretch.middle, -dir, 0.0);
        vec3 highlight = shade(vec3(0.0), stretch.middle, -dir, 0.0);
        return vec4(shade_premultiplied(segment.rgb, segment.a, lit, highlight), segment.a);
    }
#endif
#ifdef STACKS
    vec4 tf = PRE_CLASSIFIED ? transfer_of_premultiplied(texel) : classify(s);
#else
    vec4 tf = transfer_of(s, to_texture(at));
#endif
    float alpha = opacity_of_depth(tf.a * stretch.span * frame.params.z);
#if defined(LIGHT_PASS)
    return vec4(0.0, 0.0, 0.0, alpha); // attenuation only
#else
    return vec4(shade(tf.rgb, at, -dir, tf.a) * alpha, alpha);
#endif
#endif
}

#ifdef INTERIOR
void main() {
#ifdef STACKS
    vec4 texel = stack_texel(layer, stack_uv(box_texture(world)));
    float s = stack_scalar(texel);
#else
    vec4 texel = vec4(0.0);
    float s = scalar_at(world);
#endif
    // The ray's direction and spacing as the exact shader finds them, so that both give an
    // interior sample the same stretch (orthographic rays: exactly the view direction).
    bool perspective = frame.eye.w > 0.5;
    vec3 dir = perspective ? stride * inversesqrt(dot(stride, stride)) : frame.view_forward.xyz;
    float cosine = max(abs(dot(dir, frame.forward.xyz)), 1.0e-6);
#ifdef STACKS
    // Uncorrected, a sample stands for the planes' spacing along the axis.
    float stretch_length = frame.forward.w / cosine * mix(cosine, 1.0, frame.stack_v.w);
#else
    float stretch_length = frame.forward.w / cosine;
#endif
    Stretch stretch = Stretch(stretch_length, s, world + stride, stretch_length,
                              world + 0.5 * stride, world + 0.5 * stride);
    color = resident_at(world) ? sample_output(s, texel, world, dir, stretch) : vec4(0.0);
}
#else
void main() {
#ifdef STACKS
    // This plane's layer coordinate is exact (flat): whole where it is one of the volume's
    // slices.
    vec4 texel = stack_texel(layer, stack_uv(box_texture(world)));
    float s = stack_scalar(texel);
#else
    float s = scalar_at(world);
#endif
    vec3 axis = frame.forward.xyz;
    vec3 dir;
    vec3 origin;
    float t_sample;
    float t_min = 0.0; // where the ray starts
#if defined(LIGHT_PASS)
    // The light's parallel rays, parametrised from a point well outside the box.
    dir = frame.light_dir.xyz;
    t_sample = 4.0;
    origin = world - t_sample * dir;
#else
    // Both rays are built and the camera's kind selects one: a branch on a uniform alone is
    // what lavapipe recompiles per draw (docs/PERFORMANCE.md, "Uniform branches").
    // Orthographic rays run along the camera's view direction, whatever the slicing axis,
    // from the plane through the eye that they start on (the host's near plane).
    bool perspective = frame.eye.w > 0.5;
    vec3 along_view = frame.view_forward.xyz;
    // Distances along the ray are measured from the sample itself, which starts `from_start`
    // after the ray does: an eye 1e6 box units away holds its position in f32 to 0.06, and
    // so did every distance from it, where the box's own coordinates keep their precision.
    float inverse_length = inversesqrt(dot(ray, ray));
    float from_start = perspective ? dot(ray, ray) * inverse_length : dot(ray, along_view);
    dir = perspective ? ray * inverse_length : along_view;
    origin = world;
    t_sample = 0.0;
    t_min = -from_start;
#endif
    float cosine = max(abs(dot(dir, axis)), 1.0e-6);
    float spacing = frame.forward.w / cosine;
#ifdef STACKS
    // The length a sample stands for, scaled back to the slice spacing when uncorrected.
    float length_scale = mix(cosine, 1.0, frame.stack_v.w);
#else
    float length_scale = 1.0;
#endif
    vec2 range = box_range_from(origin, dir, frame.half_extent.xyz, t_min);
#if !defined(LIGHT_PASS)
    // The eye's ray stops at the host's opaque scene; the light's passes through it. Samples
    // nearer than the near plane are clipped away: the first one drawn stands for the stretch
    // from the entry.
    range.y = min(range.y, opaque_distance(gl_FragCoord.xy, origin, dir));
    float first = max(range.x, near_distance(origin, dir));
#else
    float first = range.x;
#endif
    vec3 at = world;
    // Whether a sample lies inside the span, and whether its neighbours do, is decided against
    // the span's ends pulled in by `slack`: far more than the f32 rounding of `t` and far less
    // than a spacing. A plane exactly on a face (the exit a whole number of spacings from the
    // first plane) is then outside for its own fragment and for its neighbour's alike; compared
    // with the ends themselves, rounding had both count the last stretch (a constant medium
    // 20 % too opaque).
    float slack = 1.0e-4 * spacing + 4.0e-7 * max(abs(range.x), abs(range.y));
    float entry_bound = first + slack;
    float exit_bound = range.y - slack;
    // A ray that passes through the box between two planes without crossing either inside it
    // (a box thinner than the spacing, an edge, a corner): the plane whose slab holds the
    // middle of its stretch in view stands for the whole stretch, sampled there. The slabs tile space, so
    // exactly one plane does; the proxies are grown (stack_layers.z) so that it reaches the
    // ray. A stretch that holds a plane is never within half a spacing of another one.
    float middle = 0.5 * (first + range.y);
    bool outside = t_sample < entry_bound || t_sample > exit_bound;
    // Half-open, so that a middle exactly between two planes goes to one of them.
    float from_middle = middle - t_sample;
    bool nearest = from_middle > -0.5 * spacing && from_middle <= 0.5 * spacing;
    if (outside && first < range.y && nearest) {
        t_sample = middle;
        at = origin + t_sample * dir;
#ifdef STACKS
        texel = stack_at(at);
        s = stack_scalar(texel);
#else
        s = scalar_at(at);
#endif
    }
    if (t_sample < entry_bound || t_sample > exit_bound) {
        discard; // in the proxy's margin, behind the eye or the opaque scene: stands for nothing
    }
    // The stretch (segment_length's), and pre-integration's segment from this sample to the
    // next (from the ray's entry for the first, to its exit for the last): they tile the span.
    bool first_sample = t_sample - spacing < entry_bound;
    float t_end = t_sample + spacing > exit_bound ? range.y : t_sample + 0.5 * spacing;
    float t_front = first_sample ? range.x : t_sample;
    float t_back = t_sample + spacing > exit_bound ? range.y : t_sample + spacing;
    Stretch stretch;
    stretch.span = segment_length(t_sample, spacing, range, first, slack) * length_scale;
    stretch.front = t_front == t_sample ? s : sample_scalar(origin + t_front * dir);
    stretch.back = origin + t_back * dir;
    stretch.segment = (t_back - t_front) * length_scale;
    stretch.middle = origin + 0.5 * (t_front + t_back) * dir;
    stretch.second = origin + t_end * dir;
#if defined(SCALAR)
    // A ray's first sample also looks at the ray's entry (a third fetch, in the exactly
    // clipped fragments alone where the interiors are drawn apart).
    float s_entry = sample_scalar(origin + range.x * dir);
    s = first_sample ? (MODE == 3u ? min(s, s_entry) : max(s, s_entry)) : s;
#endif
#ifndef STACKS
    vec4 texel = vec4(0.0);
#endif
    // A sample in another pass's brick (several passes over groups of bricks) adds nothing,
    // and still marks the plane's pixel for the stencil test.
    color = resident_at(at) ? sample_output(s, texel, at, dir, stretch) : vec4(0.0);
}
#endif

// Opacity 1 - exp(-tau) of optical depth tau, without the cancellation of 1 - exp(-tau) in
// fp32 for small tau: a fourth-order series below 0.05 (truncation below 5.3e-8 relative),
// and above it the subtraction loses at most half an ulp of 1 against tau >= 0.05, 6e-7
// relative (docs/ACCURACY.md, "The opacity correction in f32").
float opacity_of_depth(float tau) {
    return tau < 0.05 ? tau * (1.0 - tau * (0.5 - tau * (1.0 / 6.0 - tau / 24.0)))
                      : 1.0 - exp(-tau);
}

// The length of ray a slice sample at t_sample stands for, with the neighbouring slices'
// samples at t_sample -+ spacing: half-way to each, or up to the box's boundary (range) where
// a neighbour falls outside it. `first` is the nearest t a drawn sample can have (the entry, or
// the near plane where that clips samples inside the box): a sample with no drawn neighbour
// before it stands for the stretch from the entry. Whether a neighbour is drawn is decided
// against the ends pulled in by `slack`, as the neighbour's own fragment decides it.
float segment_length(float t_sample, float spacing, vec2 range, float first, float slack) {
    float start = (t_sample - spacing < first + slack) ? range.x : t_sample - 0.5 * spacing;
    float end = (t_sample + spacing > range.y - slack) ? range.y : t_sample + 0.5 * spacing;
    return max(end - start, 0.0);
}

// Where the ray origin + t dir is inside the box [-h, h]: (t_enter, t_exit) with t_enter
// clamped at t_min; t_enter >= t_exit when it misses.
vec2 box_range_from(vec3 origin, vec3 dir, vec3 h, float t_min) {
    // Replace zero components so the slab test stays finite (a tiny component acts as zero).
    vec3 inverse = 1.0 / mix(dir, vec3(1.0e-30), equal(dir, vec3(0.0)));
    vec3 a = (-h - origin) * inverse;
    vec3 b = (h - origin) * inverse;
    vec3 lo = min(a, b);
    vec3 hi = max(a, b);
    return vec2(max(max(max(lo.x, lo.y), lo.z), t_min), min(min(hi.x, hi.y), hi.z));
}

// box_range_from with the ray starting at its origin (t >= 0).
vec2 box_range(vec3 origin, vec3 dir, vec3 h) {
    return box_range_from(origin, dir, h, 0.0);
}

// Pre-integrated classification (docs/MODEL.md §3), chosen when the pipeline is built
// (`SharedBindings::fragment_constants`). Needs optics.glsl's `opacity_of_depth` and
// bindings.glsl's `preintegration`: (premultiplied colour, optical depth) of a segment of the
// table's length from s_f (x) to s_b (y).
layout(constant_id = 2) const bool PREINTEGRATED = false;

// The segment of length `length` from scalar `front` to `back`: (premultiplied colour,
// opacity). The table's depth, for segments of `table_length`, scales with the length exactly
// (s runs linearly along it); its colour keeps its ratio to the opacity, exact at the table's
// own length and for a constant colour.
vec4 preintegrated_segment(float front, float back, float length, float table_length) {
    float n = float(textureSize(preintegration, 0).x);
    vec4 entry = textureLod(preintegration, (vec2(front, back) * (n - 1.0) + 0.5) / n, 0.0);
    float alpha = opacity_of_depth(entry.a * length / table_length);
    float table_alpha = opacity_of_depth(entry.a);
    vec3 colour = table_alpha > 0.0 ? entry.rgb * (alpha / table_alpha) : vec3(0.0);
    return vec4(colour, alpha);
}

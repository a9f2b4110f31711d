// Pre-interpolative classification (docs/MODEL.md §3), chosen when the pipeline is built: a
// specialization constant (`SharedBindings::fragment_constants`), so no uniform branch.
layout(constant_id = 1) const bool PRE_CLASSIFIED = false;
// Its voxels are bindings.glsl's `classified`.

// A classified texel c (premultiplied) as the transfer function's sample: rgb colour, its
// division by the opacity a undone (0 where a = 0), and a turned into the depth -ln(1 - a)
// the table would hold.
vec4 transfer_of_premultiplied(vec4 c) {
    float a = clamp(c.a, 0.0, 1.0);
    vec3 rgb = a > 0.0 ? c.rgb / a : vec3(0.0);
    // -ln(1 - a) by its series where 1 - a would lose a's digits; opaque as the table's 1e30.
    float depth = a < 1.0e-3 ? a * (1.0 + a * (0.5 + a / 3.0)) : min(-log(1.0 - a), 1.0e30);
    return vec4(rgb, depth);
}

// The transfer function's sample at texture coordinate t, whose interpolated scalar is s: rgb
// colour and a = optical depth of one opacity unit. Post: the table at s (the includer's
// `classify`). Pre: the classified voxels interpolated at t.
vec4 transfer_of(float s, vec3 t) {
    if (PRE_CLASSIFIED) {
        return transfer_of_premultiplied(textureLod(classified, t, 0.0));
    }
    return classify(s);
}

// normalize(l + v), or zero when the light faces the eye exactly (no highlight, as on the CPU).
vec3 half_vector(vec3 l, vec3 v) {
    vec3 sum = l + v;
    float len = length(sum);
    return len > 1.0e-6 ? sum / len : vec3(0.0);
}

// |n.h|^p, and 1 for p = 0 (pow(0, 0) is undefined). Both sides are computed and one is
// selected: a branch on the uniform p alone is what lavapipe recompiles per draw.
float specular_term(vec3 n, vec3 h, float p) {
    float powered = pow(max(abs(dot(n, h)), 1.0e-30), p);
    return p > 0.0 ? powered : 1.0;
}

// A premultiplied colour c of opacity alpha shaded as an unpremultiplied one is: the diffuse
// factor (lit - highlight, from shading white and black) scales c, the highlight is added
// weighted by the opacity.
vec3 shade_premultiplied(vec3 c, float alpha, vec3 lit, vec3 highlight) {
    return c * (lit - highlight) + alpha * highlight;
}

// Blinn-Phong of docs/MODEL.md §5: c' = c (ka + kd |n.l|) + ks |n.h|^p, two-sided, n = -g / |g|;
// unshaded where |g| < 1e-6. k = (ka, kd, ks, p); l towards the light, v towards the eye.
vec3 blinn_phong(vec3 c, vec3 g, vec3 l, vec3 v, vec4 k) {
    float magnitude = length(g);
    if (magnitude < 1.0e-6) {
        return c;
    }
    vec3 n = -g / magnitude;
    vec3 h = half_vector(l, v);
    float specular = specular_term(n, h, k.w);
    return c * (k.x + k.y * abs(dot(n, l))) + k.z * specular;
}

// docs/MODEL.md §6 with §5: the diffuse and specular terms lit by the light that arrives, li;
// a sample without a gradient gets the unshadowed share plus what arrives.
vec3 blinn_phong_lit(vec3 c, vec3 g, vec3 l, vec3 v, vec4 k, vec3 li, float ambient) {
    float magnitude = length(g);
    if (magnitude < 1.0e-6) {
        return c * (ambient + li);
    }
    vec3 n = -g / magnitude;
    vec3 h = half_vector(l, v);
    float specular = specular_term(n, h, k.w);
    return c * (k.x + k.y * abs(dot(n, l)) * li) + k.z * specular * li;
}

// docs/MODEL.md §5's gradient at texture coordinate t by central differences one voxel either side,
// divided by the physical distance between them (`twice_spacing`). `scalar_at_texture` is
// the includer's windowed scalar lookup.
vec3 central_gradient(vec3 t, vec3 voxel, vec3 twice_spacing) {
    vec3 g;
    g.x = scalar_at_texture(t + vec3(voxel.x, 0.0, 0.0)) - scalar_at_texture(t - vec3(voxel.x, 0.0, 0.0));
    g.y = scalar_at_texture(t + vec3(0.0, voxel.y, 0.0)) - scalar_at_texture(t - vec3(0.0, voxel.y, 0.0));
    g.z = scalar_at_texture(t + vec3(0.0, 0.0, voxel.z)) - scalar_at_texture(t - vec3(0.0, 0.0, voxel.z));
    return g / twice_spacing;
}

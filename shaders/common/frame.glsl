// Per-frame parameters shared by the slicing passes. Mirrors `render::slice3d::FrameUniforms`.
layout(set = 0, binding = 0, std140) uniform Frame {
    mat4 clip_from_world;
    vec4 eye;          // xyz: eye (box space); w: 1 for perspective, 0 for orthographic
    vec4 forward;      // xyz: view direction f; w: slice spacing along f (box units)
    vec4 half_extent;  // xyz: h, the box is [-h, h]; w: depth of slice 0 from the eye along f
    vec4 background;   // rgb: background colour; w: proxy-geometry margin (box units)
    vec4 params;       // x, y: s = clamp(texel * x + y, 0, 1); z: 1 / opacity_unit; w: table size
    uvec4 counts;      // x: slice count; y: 1 if slices are drawn back to front; z: coverage
                       // value written by scalar (MIP/MinIP) passes
} frame;

layout(set = 0, binding = 1) uniform sampler3D volume;
layout(set = 0, binding = 2) uniform sampler1D transfer;

// Whether box-space point p is inside the volume's box [-h, h].
bool inside_box(vec3 p) {
    return all(lessThanEqual(abs(p), frame.half_extent.xyz));
}

// The normalised scalar s at box-space point p (SPEC §1: texture coordinate (p + h) / 2h).
float scalar_at(vec3 p) {
    vec3 t = p / (2.0 * frame.half_extent.xyz) + 0.5;
    float texel = textureLod(volume, t, 0.0).r;
    return clamp(texel * frame.params.x + frame.params.y, 0.0, 1.0);
}

// The transfer function at s: rgb colour, a = optical depth of one opacity unit.
vec4 classify(float s) {
    float n = frame.params.w;
    return textureLod(transfer, (s * (n - 1.0) + 0.5) / n, 0.0);
}

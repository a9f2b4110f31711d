#version 460
// The fill-rate roofline's fragments: `trivial` writes a constant; `fetch` does what a slice
// fragment cannot do without, one trilinear 3D-texture fetch and one transfer-function lookup,
// then opacity of the looked-up optical depth, premultiplied; `extremum` what a MIP or MinIP
// slice fragment does, two fetches half a layer apart and their maximum.
//! variant trivial TRIVIAL
//! variant fetch FETCH
//! variant extremum FETCH EXTREMUM

layout(push_constant) uniform Push {
    // x, y: 1 / width, 1 / height; z: 1 / layers; w: sample length over the opacity unit
    vec4 scale;
} push;

layout(location = 0) out vec4 color;

#ifdef FETCH
layout(set = 0, binding = 0) uniform sampler3D volume;
layout(set = 0, binding = 1) uniform sampler1D transfer;
layout(location = 0) flat in uint layer;
#endif

void main() {
#ifdef FETCH
    vec3 t = vec3(gl_FragCoord.xy * push.scale.xy, (float(layer) + 0.5) * push.scale.z);
    float s = textureLod(volume, t, 0.0).r;
#ifdef EXTREMUM
    float next = textureLod(volume, t + vec3(0.0, 0.0, 0.5 * push.scale.z), 0.0).r;
    color = vec4(max(s, next), 0.0, 0.0, 1.0);
    return;
#endif
    vec4 tf = textureLod(transfer, s, 0.0);
    float alpha = 1.0 - exp(-tf.a * push.scale.w);
    color = vec4(tf.rgb * alpha, alpha);
#else
    color = vec4(push.scale.w * 0.002);
#endif
}

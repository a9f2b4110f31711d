// The set-0 bindings every renderer shares, declared once: `src/render/bindings.rs` builds the
// sets with these numbers (a unit test there reads this file's `BINDING_` lines), and the
// reflection test (`src/gpu_interface.rs`) checks every shader's SPIR-V against the Rust
// layouts. A bricked volume (BRICKED) binds its pool at BINDING_VOLUME, and its page table and
// pool uniforms at BINDING_PAGE_TABLE and BINDING_POOL (stand-ins otherwise). The uniform block at BINDING_UNIFORMS is each technique's own (frame.glsl,
// cast.glsl); bindings 3, 5 to 8, 12 and 13 are each method's own.
#ifndef DVR_BINDINGS_GLSL
#define DVR_BINDINGS_GLSL

#define BINDING_UNIFORMS 0
#define BINDING_VOLUME 1
#define BINDING_TRANSFER 2
#define BINDING_GRADIENTS 4
#define BINDING_DEPTH 9
#define BINDING_CLASSIFIED 10
#define BINDING_PREINTEGRATION 11
#define BINDING_REGION 14
#define BINDING_PAGE_TABLE 15
#define BINDING_POOL 16

layout(set = 0, binding = BINDING_VOLUME) uniform sampler3D volume;
layout(set = 0, binding = BINDING_TRANSFER) uniform sampler1D transfer;
#ifdef GRADIENT_VOLUME
// Precomputed gradients (xyz) and the scalar (w); bound only when shading uses them.
layout(set = 0, binding = BINDING_GRADIENTS) uniform sampler3D gradients;
#endif
// The host's depth; a 1x1 stand-in when the host gives none.
layout(set = 0, binding = BINDING_DEPTH) uniform sampler2D host_depth;
// The classified voxels, premultiplied (a r, a g, a b, a); a 1x1x1 stand-in under post.
layout(set = 0, binding = BINDING_CLASSIFIED) uniform sampler3D classified;
// The pre-integration table; the depth stand-in when not pre-integrating.
layout(set = 0, binding = BINDING_PREINTEGRATION) uniform sampler2D preintegration;
// Where the volume is drawn in the target (TargetView::region): xy its offset in pixels.
layout(set = 0, binding = BINDING_REGION) uniform TargetRegion {
    vec4 offset;
} target_region;

// Whether `volume` is a brick pool, sampled through the page table (`to_texture` in
// frame.glsl and cast.glsl): fixed when the pipeline is built (`SharedBindings::fragment_constants`).
layout(constant_id = 6) const bool BRICKED = false;
#include "bricks.glsl"

#endif

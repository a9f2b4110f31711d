#version 460
// Samples a texture at given coordinates through the same sampler the renderers use, so tests
// can compare the GPU's reconstruction with the CPU's.
//! variant volume PROBE_VOLUME
//! variant table PROBE_TABLE
//! variant bricked PROBE_VOLUME PROBE_BRICKED

layout(local_size_x = 64) in;

#ifdef PROBE_VOLUME
layout(set = 0, binding = 0) uniform sampler3D probed;
#else
layout(set = 0, binding = 0) uniform sampler1D probed;
#endif
layout(set = 0, binding = 1, std430) readonly buffer Coordinates { vec4 coordinates[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Results { vec4 results[]; };
layout(push_constant) uniform Push { uint count; } push;

#ifdef PROBE_BRICKED
// `probed` is the pool; coordinates are the single image's.
#define BINDING_PAGE_TABLE 3
#define BINDING_POOL 4
#include "../common/bricks.glsl"
#endif

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i >= push.count) {
        return;
    }
#if defined(PROBE_BRICKED)
    bool resident;
    vec3 t = pool_coordinate(coordinates[i].xyz, resident);
    results[i] = resident ? textureLod(probed, t, 0.0) : vec4(-1.0);
#elif defined(PROBE_VOLUME)
    results[i] = textureLod(probed, coordinates[i].xyz, 0.0);
#else
    results[i] = textureLod(probed, coordinates[i].x, 0.0);
#endif
}

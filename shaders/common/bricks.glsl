// A bricked volume's addressing (docs/MODEL.md, "Bricks and levels"; volume::pool): the
// page table (R32_UINT: a brick's slot plus one, 0 where it is not resident) and the pool's
// uniform block (`PoolUniforms`), at the set-0 bindings BINDING_PAGE_TABLE and BINDING_POOL
// that the includer defines.
//
// A sample at texture coordinate t of the single image lies at voxel-centre position
// p = t * dims - 0.5. The brick that serves it is the one owning floor(p) (the first or last
// brick past the volume's edges). Its slot holds the brick's voxels from (brick * owned - halo)
// on, the voxels past the volume repeated from its edge as the single image's clamp-to-edge
// filter repeats them; the pool position is the slot's corner plus p less that origin: an
// integer offset, which keeps p's fractional part and so the filter's weights. The halo covers
// every texel trilinear filtering reads there and one more voxel either side, so central
// differences taken at the pool position (`pool_texel` apart) read what they read in the
// single image. p is held to [-1, dims]: beyond it the single image gives the edge voxel at p
// and at its neighbours, as the held position does.

layout(set = 0, binding = BINDING_PAGE_TABLE) uniform usampler3D page_table;
layout(set = 0, binding = BINDING_POOL, std140) uniform BrickPool {
    uvec4 dims;   // xyz: the level's voxels
    uvec4 bricks; // xyz: its bricks
    uvec4 brick;  // x: voxels a brick owns per side; y: voxels a stored brick has; z: the halo
    uvec4 slots;  // xyz: slots of the pool
} pool;

// The slot of `brick` in a pool of `slots` per axis, x fastest.
ivec3 pool_slot(uint slot) {
    uvec3 slots = pool.slots.xyz;
    return ivec3(slot % slots.x, (slot / slots.x) % slots.y, slot / (slots.x * slots.y));
}

// The pool's texture coordinate for the single image's t; `resident` false where the page
// table has no slot for the brick.
vec3 pool_coordinate(vec3 t, out bool resident) {
    vec3 dims = vec3(pool.dims.xyz);
    vec3 p = clamp(t * dims - 0.5, vec3(-1.0), dims);
    int owned = int(pool.brick.x);
    ivec3 voxel = clamp(ivec3(floor(p)), ivec3(0), ivec3(pool.dims.xyz) - 1);
    ivec3 brick = min(voxel / owned, ivec3(pool.bricks.xyz) - 1);
    uint entry = texelFetch(page_table, brick, 0).r;
    resident = entry != 0u;
    ivec3 corner = pool_slot(max(entry, 1u) - 1u) * int(pool.brick.y);
    vec3 origin = vec3(brick * owned - int(pool.brick.z));
    vec3 position = vec3(corner) + (p - origin);
    vec3 pool_dims = vec3(pool.slots.xyz * pool.brick.y);
    return (position + 0.5) / pool_dims;
}

// One voxel of the pool in its texture coordinates: the step of central differences taken
// at a pool coordinate (the halo holds both neighbours).
vec3 pool_texel() {
    return 1.0 / vec3(pool.slots.xyz * pool.brick.y);
}

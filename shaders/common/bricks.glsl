// A bricked volume's addressing (docs/MODEL.md, "Bricks and levels"; volume::pool): the
// page table (RGBA32I per brick: xyz the pool texel of the level's voxel 0 as the brick's
// slot places it, w 1 where it is resident) and the pool's uniform block (`PoolUniforms`), at
// the set-0 bindings BINDING_PAGE_TABLE and BINDING_POOL that the includer defines.
//
// A sample at texture coordinate t of the single image lies at voxel-centre position
// p = t * dims - 0.5. The brick that serves it is the one owning floor(p) (the first or last
// brick past the volume's edges). Its slot holds the brick's voxels from (brick * owned - halo)
// on, the voxels past the volume repeated from its edge as the single image's clamp-to-edge
// filter repeats them; the pool position is p plus the brick's entry (the slot's corner less
// that origin): an integer offset, which keeps p's fractional part and so the filter's
// weights. The halo covers every texel trilinear filtering reads there and one more voxel
// either side, so central differences taken at the pool position (`pool_texel` apart) read
// what they read in the single image. p is held to [-1, dims]: beyond it the single image gives the edge voxel at p
// and at its neighbours, as the held position does.

layout(set = 0, binding = BINDING_PAGE_TABLE) uniform isampler3D page_table;
layout(set = 0, binding = BINDING_POOL, std140) uniform BrickPool {
    uvec4 dims;   // xyz: the level's voxels
    uvec4 bricks; // xyz: its bricks
    uvec4 brick;  // x: voxels a brick owns per side; y: voxels a stored brick has; z: the halo;
                  // w: log2 of x
    uvec4 slots;  // xyz: slots of the pool
    vec4 texel;   // xyz: one pool texel in its texture coordinates
} pool;

// The pool's texture coordinate for the single image's t; `resident` false where the page
// table has no slot for the brick.
vec3 pool_coordinate(vec3 t, out bool resident) {
    vec3 dims = vec3(pool.dims.xyz);
    vec3 p = clamp(t * dims - 0.5, vec3(-1.0), dims);
    ivec3 voxel = clamp(ivec3(floor(p)), ivec3(0), ivec3(pool.dims.xyz) - 1);
    ivec3 brick = min(voxel >> int(pool.brick.w), ivec3(pool.bricks.xyz) - 1);
    ivec4 entry = texelFetch(page_table, brick, 0);
    resident = entry.w != 0;
    return (p + vec3(entry.xyz) + 0.5) * pool.texel.xyz;
}

// One voxel of the pool in its texture coordinates: the step of central differences taken
// at a pool coordinate (the halo holds both neighbours).
vec3 pool_texel() {
    return pool.texel.xyz;
}

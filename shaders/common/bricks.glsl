// A bricked volume's addressing (docs/MODEL.md, "Bricks and levels"; volume::pool): the
// includer declares `page_table` (usampler3D, R32_UINT: a brick's slot plus one) and the
// uniform block `pool` (`PoolUniforms`), before including this file.
//
// A sample at texture coordinate t of the single image lies at voxel-centre position
// p = t * dims - 0.5, held to [0, dims - 1]: past the edge voxel's centre the single image's
// clamp-to-edge filter gives the edge voxel, as the held position does, and inside it the
// position (and so the weights) is unchanged. The brick that serves it is the one owning
// floor(p), whose halo holds floor(p) + 1 (the edge voxel repeated past the volume). Its
// slot holds the brick's voxels from (brick * owned - halo) on, so the pool
// position is the slot's corner plus p less that origin: an integer offset, which keeps p's
// fractional part and so the filter's weights. The halo covers every texel trilinear
// filtering reads there, and one more voxel either side for central differences.

// The slot of `brick` in a pool of `slots` per axis, x fastest.
ivec3 pool_slot(uint slot) {
    uvec3 slots = pool.slots.xyz;
    return ivec3(slot % slots.x, (slot / slots.x) % slots.y, slot / (slots.x * slots.y));
}

// The pool's texture coordinate for the single image's t; `resident` false where the page
// table has no slot for the brick.
vec3 pool_coordinate(vec3 t, out bool resident) {
    vec3 dims = vec3(pool.dims.xyz);
    vec3 p = clamp(t * dims - 0.5, vec3(0.0), dims - 1.0);
    int owned = int(pool.brick.x);
    ivec3 brick = min(ivec3(floor(p)) / owned, ivec3(pool.bricks.xyz) - 1);
    uint entry = texelFetch(page_table, brick, 0).r;
    resident = entry != 0u;
    ivec3 corner = pool_slot(max(entry, 1u) - 1u) * int(pool.brick.y);
    vec3 origin = vec3(brick * owned - int(pool.brick.z));
    vec3 position = vec3(corner) + (p - origin);
    vec3 pool_dims = vec3(pool.slots.xyz * pool.brick.y);
    return (position + 0.5) / pool_dims;
}

#version 460
// One axis of each brick's Chebyshev (L-infinity) distances, in bricks, to the nearest visible
// brick (x) and to the nearest empty one (y) (Cohen and Sheffer's proximity clouds, for both
// kinds): run along x, y and z in turn from (0, FAR) for a visible brick and (FAR, 0) for an
// empty one, each pass takes min over its row of max(|offset|, input). A brick at distance
// d >= 1 from the other kind is the centre of a cube of 2d - 1 bricks on a side all of its
// own kind, which a ray crosses without looking at the grid again. The `combine` variant then
// packs the pair for the ray casters: an empty brick's distance to a visible one, or a visible
// brick's distance to an empty one with VISIBLE set.
//
// The axis passes run one invocation per row, each sweeping it back to front and then front to
// back: O(n) per row, where each brick taking the min over its whole row was O(n^2) (12.7 s
// of a 512^3 volume's 16 s on lavapipe). Along x the inputs are 0 or FAR, and the min is the
// distance to the nearest 0 (`nearest`); along y and z a queue of the bricks that can still be
// nearest gives it (`axis`).
//! variant nearest NEAREST
//! variant axis AXIS
//! variant combine COMBINE

layout(local_size_x = 64) in;

layout(set = 0, binding = 0, std430) readonly buffer Source { uvec2 source[]; };
layout(set = 0, binding = 1, std430) buffer Destination { uvec2 destination[]; };
layout(set = 0, binding = 2, std430) writeonly buffer Packed { uint packed_distance[]; };
// The queues of `axis`, each row's in its own bricks' slots.
layout(set = 0, binding = 3, std430) buffer Queue { uint queue[]; };
layout(push_constant) uniform Push {
    uvec4 grid;  // xyz: brick grid; w: the axis of this pass
} push;

// Set in a visible brick's packed distance (march.glsl reads it); distances stay below it.
const uint VISIBLE = 65536u;
// visibility.comp's "none of that kind (yet)".
const uint FAR = 65535u;
// A queue entry: the brick's input above its position in the row (rows are at most 16384
// bricks, inputs at most FAR).
const uint POSITION_BITS = 14u;
const uint POSITION_MASK = (1u << POSITION_BITS) - 1u;

#ifdef AXIS
uint distance_to(uint entry, uint i) {
    return uint(abs(int(entry & POSITION_MASK) - int(i)));
}

// Brick i's min over the bricks j at or before it in the sweep's direction of
// max(|i - j|, input j); the second sweep also takes the min with the first's in
// `destination`. A queued brick is passed over for good once a later one's input is no
// larger (that one is nearer to every brick still to come), so the queue's inputs rise from
// front to back while their distances fall: the front is the nearest until its distance
// reaches the next one's input, and from then on never again. The entries at the queue's
// ends are kept in registers: most steps touch no other.
void sweep(uint base, uint stride, uint n, uint component, bool second) {
    // The queue is slots [head, tail) of the row; front = slot head, after = slot head + 1
    // (while there are two), back = slot tail - 1.
    uint head = 0u;
    uint tail = 0u;
    uint front = 0u;
    uint after = 0u;
    uint back = 0u;
    for (uint step = 0u; step < n; ++step) {
        uint i = second ? step : n - 1u - step;
        uint at = base + i * stride;
        uint value = source[at][component];
        while (tail > head && (back >> POSITION_BITS) >= value) {
            --tail;
            if (tail > head) {
                back = queue[base + (tail - 1u) * stride];
            }
        }
        back = value << POSITION_BITS | i;
        queue[base + tail * stride] = back;
        ++tail;
        if (tail - head == 1u) {
            front = back;
        } else if (tail - head == 2u) {
            after = back;
        }
        while (tail - head >= 2u && distance_to(front, i) >= (after >> POSITION_BITS)) {
            ++head;
            front = after;
            if (tail - head >= 2u) {
                after = queue[base + (head + 1u) * stride];
            }
        }
        uint nearest = max(distance_to(front, i), front >> POSITION_BITS);
        if (second) {
            nearest = min(nearest, destination[at][component]);
        }
        destination[at][component] = nearest;
    }
}
#endif

void main() {
    // Dispatched as a 2-D grid of groups so that large grids stay within the group-count limit.
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    uvec3 grid = push.grid.xyz;
#ifdef COMBINE
    if (index >= grid.x * grid.y * grid.z) {
        return;
    }
    uvec2 d = min(source[index], uvec2(VISIBLE - 1u));
    packed_distance[index] = d.x == 0u ? VISIBLE | d.y : d.x;
#elif defined(NEAREST)
    // Along x: each row is x-contiguous from its first brick.
    if (index >= grid.y * grid.z) {
        return;
    }
    uint base = index * grid.x;
    // Where each component's last 0 so far lies, once there is one.
    uvec2 found = uvec2(0u);
    uvec2 zero = uvec2(0u);
    for (uint i = 0u; i < grid.x; ++i) {
        bvec2 is_zero = equal(source[base + i], uvec2(0u));
        zero = mix(zero, uvec2(i), is_zero);
        found = max(found, uvec2(is_zero));
        destination[base + i] = mix(uvec2(FAR), uvec2(i) - zero, bvec2(found));
    }
    found = uvec2(0u);
    for (uint k = grid.x; k > 0u; --k) {
        uint i = k - 1u;
        bvec2 is_zero = equal(source[base + i], uvec2(0u));
        zero = mix(zero, uvec2(i), is_zero);
        found = max(found, uvec2(is_zero));
        uvec2 ahead = mix(uvec2(FAR), zero - uvec2(i), bvec2(found));
        destination[base + i] = min(destination[base + i], ahead);
    }
#else
    uint axis = push.grid.w;
    uint n = grid[axis];
    if (index >= grid.x * grid.y * grid.z / n) {
        return;
    }
    // The row's first brick and the step between its bricks, along y or z.
    uint base = axis == 1u ? index % grid.x + index / grid.x * grid.x * grid.y : index;
    uint stride = axis == 1u ? grid.x : grid.x * grid.y;
    for (uint component = 0u; component < 2u; ++component) {
        sweep(base, stride, n, component, false);
        sweep(base, stride, n, component, true);
    }
#endif
}

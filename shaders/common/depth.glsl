// The host's opaque scene through its depth buffer (docs/MODEL.md §9): the distance along the
// ray origin + t dir (dir of unit length) to the surface seen at fragment `frag`, from the depth
// the host's projection wrote there, unprojected with `box_from_clip`; "infinitely far" where
// `info.x` says no depth is bound or the surface lies at infinity (a reversed-Z infinite far
// plane's clear value). `info.yz` is one over the target's size.
const float NO_SURFACE = 3.0e38;

// Whether the renderer was made for a host depth (`TargetDesc::depth_format`): without one the
// pipeline is built with this false, and the depth fetch and its unprojection compile out.
layout(constant_id = 3) const bool HOST_DEPTH = true;

float host_surface_distance(sampler2D depth, mat4 box_from_clip, vec4 info, vec2 frag,
                            vec3 origin, vec3 dir) {
    // The flag selects, never branches (a branch on a uniform alone is what lavapipe
    // recompiles per draw).
    float d = texelFetch(depth, ivec2(frag), 0).r;
    vec4 h = box_from_clip * vec4(frag * info.yz * 2.0 - 1.0, d, 1.0);
    // A surface in front has h.w = 1 / clip w > 0; 0 is a point at infinity.
    bool surface = info.x > 0.5 && h.w > 1.0e-30;
    float distance = dot(h.xyz / max(h.w, 1.0e-30) - origin, dir);
    return surface ? distance : NO_SURFACE;
}

float opaque_distance_of(sampler2D depth, mat4 box_from_clip, vec4 info, vec2 frag, vec3 origin,
                         vec3 dir) {
    if (HOST_DEPTH) {
        return host_surface_distance(depth, box_from_clip, info, frag, origin, dir);
    }
    return NO_SURFACE;
}

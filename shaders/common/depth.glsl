// The host's opaque scene through its depth buffer (docs/MODEL.md §9): the distance along the
// ray origin + t dir (dir of unit length) to the surface seen at fragment `frag`, from the depth
// the host's projection wrote there, unprojected with `box_from_clip`; "infinitely far" where
// `info.x` says no depth is bound or the surface lies at infinity (a reversed-Z infinite far
// plane's clear value). `info.yz` is one over the size of the target's region.
// `frag` is the fragment's gl_FragCoord.xy: in the target's image for a pass onto it, in the
// region for a pass into one of the renderer's own images (of the region's size).
const float NO_SURFACE = 3.0e38;

// Whether the renderer was made for a host depth (`TargetDesc::depth_format`): without one the
// pipeline is built with this false, and the depth fetch and its unprojection compile out.
layout(constant_id = 3) const bool HOST_DEPTH = true;

// Whether the pass draws onto the host's target, whose region may lie anywhere in its image
// (TargetView::region), rather than into an image of the region's size.
layout(constant_id = 5) const bool ONTO_TARGET = false;

// The fragment's pixel in the target's region, from its gl_FragCoord.xy.
vec2 region_pixel(vec2 frag) {
    return ONTO_TARGET ? frag - target_region.offset.xy : frag;
}

float host_surface_distance(sampler2D depth, mat4 box_from_clip, vec4 info, vec2 frag,
                            vec3 origin, vec3 dir) {
    // The flag selects, never branches (a branch on a uniform alone is what lavapipe
    // recompiles per draw).
    // The host's depth covers its whole image, as the colour does.
    vec2 pixel = region_pixel(frag);
    float d = texelFetch(depth, ivec2(pixel + target_region.offset.xy), 0).r;
    vec4 h = box_from_clip * vec4(pixel * info.yz * 2.0 - 1.0, d, 1.0);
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

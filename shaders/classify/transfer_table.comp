#version 460
// The transfer table (docs/MODEL.md §2, "Updating the table") built from the function's
// pieces, for a host's update: entry i holds (r, g, b, -ln(1 - a)) of the piece whose entries
// hold i, written into the staging slot where the copy to the table image reads it. The CPU
// wrote the pieces into the same slot, after the table's texels.
//
// A piece is 16 words: its RGBA at its start and end (`from`, `to`), its transparency 1 - a
// at its start (computed in f64: no cancellation for a near 1), how far its first entry lies
// past its start and its last entry short of its end (in entries, measured in f64 as the
// CPU's table measures them), its inverse width in entries (0 for a constant piece), then its
// first entry (the search's key and the weight's origin), its last entry, its transparency
// at its end, and one word unused. The weights of both ends come from an integer (entries
// from that end) and that distance, each from its own end, and values are sums of
// non-negative terms, so no step here cancels: each keeps a few units in the last place.

layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;

layout(std430, set = 0, binding = 0) buffer Slot {
    uint words[];
} slot;
layout(push_constant) uniform TablePush {
    uvec4 shape;  // x: entries, y: pieces, z: the pieces' first word, w: 1 for half texels
    vec4 opaque;  // x: the depth stored for a = 1
} push;

const uint PIECE_WORDS = 16;

float piece_float(uint piece, uint word) {
    return uintBitsToFloat(slot.words[push.shape.z + piece * PIECE_WORDS + word]);
}

uint piece_uint(uint piece, uint word) {
    return slot.words[push.shape.z + piece * PIECE_WORDS + word];
}

vec4 piece_vec4(uint piece, uint word) {
    return vec4(piece_float(piece, word), piece_float(piece, word + 1),
                piece_float(piece, word + 2), piece_float(piece, word + 3));
}

// The last piece whose first entry is at most `entry` (the first piece starts at 0).
uint piece_of(uint entry) {
    uint lo = 0;
    uint hi = push.shape.y - 1;
    while (lo < hi) {
        uint mid = (lo + hi + 1) / 2;
        if (piece_uint(mid, 12) <= entry) {
            lo = mid;
        } else {
            hi = mid - 1;
        }
    }
    return lo;
}

// 2 atanh(u) / (2 u) for |u| <= 0.1716: the series to u^10 / 11 leaves 5e-11 relative.
float atanh_series(float u) {
    float v = u * u;
    return 1.0 + v * (1.0 / 3.0 + v * (1.0 / 5.0 + v * (1.0 / 7.0 + v * (1.0 / 9.0 + v / 11.0))));
}

// -ln(x) = -ln(1 - a) for transparency x and opacity a: 2 atanh(a / (1 + x)) where
// x >= 1 / sqrt(2), which keeps small a exact, else -e ln 2 + 2 atanh((1 - m) / (1 + m)) for
// x = m 2^e, m in [1 / sqrt(2), sqrt(2)) (frexp is exact).
float optical_depth(float a, float x) {
    const float LN_2 = 0.69314718;
    const float HALF_SQRT_2 = 0.70710678;
    if (x <= 0.0) {
        return push.opaque.x;
    }
    float depth;
    if (x >= HALF_SQRT_2) {
        float u = a / (1.0 + x);
        depth = 2.0 * u * atanh_series(u);
    } else {
        int e;
        float m = frexp(x, e);
        if (m < HALF_SQRT_2) {
            m *= 2.0;
            e -= 1;
        }
        float u = (1.0 - m) / (1.0 + m);
        depth = 2.0 * u * atanh_series(u) - float(e) * LN_2;
    }
    return min(depth, push.opaque.x);
}

void main() {
    uint entry = gl_GlobalInvocationID.x;
    if (entry >= push.shape.x) {
        return;
    }
    uint piece = piece_of(entry);
    vec4 from = piece_vec4(piece, 0);
    vec4 to = piece_vec4(piece, 4);
    vec4 place = piece_vec4(piece, 8);
    float w = 0.0;
    float keep = 1.0;
    if (place.w > 0.0) {
        uint start = piece_uint(piece, 12);
        uint end = piece_uint(piece, 13);
        w = clamp((float(int(entry) - int(start)) + place.y) * place.w, 0.0, 1.0);
        keep = clamp((float(int(end) - int(entry)) + place.z) * place.w, 0.0, 1.0);
    }
    vec4 rgba = from * keep + to * w;
    float transparency = place.x * keep + piece_float(piece, 14) * w;
    vec4 texel = vec4(rgba.rgb, optical_depth(rgba.a, transparency));
    if (push.shape.w == 1) {
        // Colours past the largest half float are held there, as the CPU's table holds them.
        texel.rgb = min(texel.rgb, vec3(65504.0));
        slot.words[2 * entry] = packHalf2x16(texel.rg);
        slot.words[2 * entry + 1] = packHalf2x16(texel.ba);
    } else {
        for (uint c = 0; c < 4; c++) {
            slot.words[4 * entry + c] = floatBitsToUint(texel[c]);
        }
    }
}

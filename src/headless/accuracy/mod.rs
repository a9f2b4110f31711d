//! The accuracy model: what each approximation a method makes may cost, in one place for its
//! two uses. [`tolerance`] predicts it before a render, to choose the fastest settings within
//! a scene's `render.tolerance` (docs/MODEL.md §8, "The accuracy budget"); [`budget`] bounds it
//! after one, per pixel, to hold a render to the CPU reference (`testing`). Both read what a
//! method does from its row in the method table (`render::methods`), and share the terms
//! below.
//!
//! Where they differ, the budget is the looser: it must hold for every pixel of an image
//! rendered on any device, while the tolerance is an estimate for 99.9 % of them. The budget
//! bounds what an early-stopped ray leaves out by the brightest colour plus the brightest
//! thing behind (the tolerance by the larger of the two, which is exact for the weights'
//! sum of 1), and rounding over `n` blends by `3 sqrt(n)` half units in the last place (the
//! tolerance by `min(n, 3 sqrt n)`).

pub mod budget;
pub mod tolerance;

use crate::model::Compositing;
use crate::render::methods::MethodRow;
use crate::target::TargetFormat;

/// The fraction of pixels held to an error: `render.tolerance`'s and the budget's.
pub const PASSING_FRACTION: f64 = 0.999;

/// What early termination at opacity `threshold` may leave out of a ray of `row`'s method
/// under `compositing`, `light` the brightest the rest of the ray can bring: `(1 - threshold)`
/// of it where the method stops rays early, else nothing.
pub fn dropped_by_termination(
    row: &MethodRow,
    compositing: Compositing,
    threshold: f64,
    light: f64,
) -> f64 {
    if row.terminates(compositing) {
        (1.0 - threshold) * light
    } else {
        0.0
    }
}

/// What one blend of `value` into `format` may round by: half a unit in its last place (of
/// the value for floats, of 1 for rgba8).
pub fn rounding_per_blend(format: TargetFormat, value: f64) -> f64 {
    let (half_ulp, relative) = format.half_ulp();
    half_ulp * if relative { value } else { 1.0 }
}

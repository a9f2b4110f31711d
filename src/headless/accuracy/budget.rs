//! What a GPU render may differ from the CPU reference by on one scene, term by term
//! ([`ErrorBudget`]): the approximations each method is documented to make (its row in the
//! method table says which it makes) and the precision the device reports, each evaluated on
//! the scene itself. `testing::check_against_reference` holds renders to it.

use glam::DVec3;

use super::{dropped_by_termination, rounding_per_blend};
use crate::camera::{intersect_box, Camera, Ray};
use crate::error::Result;
use crate::headless::Rendered;
use crate::model::{ClassifiedFormat, Compositing, Gradients};
use crate::output::FloatImage;
use crate::reference::{render_reference, ReferenceOptions, MAX_SEGMENTS_PER_RAY};
use crate::render::methods::{Kind, Planes};
use crate::scene::Scene;
use crate::transfer::TransferFunction;
use crate::volume::Volume;
use crate::vulkan::Context;

/// What a GPU method may differ from the CPU reference by on one scene, term by term: the
/// approximations the method is documented to make (docs/MODEL.md, "Where we chose") and the
/// precision the device reports, each evaluated on the scene itself.
///
/// Per pixel:
/// - `sampling`: the discretisation error at the method's step `h`, estimated by halving on the
///   reference, `4 |R(h) - R(h/2)|` widened to the pixel's neighbours (the render's own error,
///   the reference's, and slicing's plane-aligned segments);
/// - `first and last segments`: how much the reference at `h` changes when each ray's first and
///   last segments are sampled at either end rather than the middle (the methods' grids of
///   planes or steps put those samples anywhere in them), widened to the neighbours;
/// - `grid phase`: how much it changes when each ray's grid of segments is moved by a quarter,
///   a half or three quarters of a step (the methods' grids do not start at the entry; first
///   order where the field jumps), widened to the neighbours;
/// - `features thinner than the step`: one step's opacity of the densest colour where the ray
///   crosses two jumps of the field less than `h` apart;
/// - `span ends in f32`: the device's rounding of the span's ends;
/// - `filtering and table`: [`device_allowance`] (trilinear weights rounded to the device's
///   `subTexelPrecisionBits`, an 8-bit volume's filtering stages in 8 bits, classification
///   through the transfer table, and precomputed gradients interpolated from voxel centres,
///   all emulated in the reference), widened to the pixel's neighbours;
/// - `early termination` (ray casters, where the pixel's opacity, within the terms above, may
///   reach the threshold): `(1 - threshold)` of the brightest colour plus what lies behind;
/// - `framebuffer rounding`: `3 sqrt(n)` half-units in the last place of the pixel's value
///   (rgba8: of 1) for `n` blends into the framebuffer.
///
/// For every pixel: f32 arithmetic.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorBudget {
    /// The varying terms' sum per pixel and channel.
    pub per_pixel: FloatImage,
    /// The varying terms' largest values, by name.
    pub varying: Vec<(&'static str, f64)>,
    /// The uniform terms, by name.
    pub uniform: Vec<(&'static str, f64)>,
}

impl ErrorBudget {
    /// The allowed difference at pixel `index`, channel `c`.
    pub fn allowed(&self, index: usize, c: usize) -> f64 {
        let uniform: f64 = self.uniform.iter().map(|(_, v)| v).sum();
        let varying = self
            .per_pixel
            .pixels
            .get(index)
            .and_then(|p| p.get(c))
            .copied()
            .unwrap_or(0.0);
        f64::from(if varying.is_nan() { 0.0 } else { varying }) + uniform
    }

    /// The pixels of `actual` whose difference from `reference` exceeds the budget on some
    /// channel (NaN always does).
    /// Images of another size than the budget's fail everywhere.
    pub fn failing_pixels(&self, actual: &FloatImage, reference: &FloatImage) -> usize {
        let size = self.per_pixel.pixels.len();
        if actual.pixels.len() != size || reference.pixels.len() != size {
            return size.max(actual.pixels.len());
        }
        actual
            .pixels
            .iter()
            .zip(&reference.pixels)
            .enumerate()
            .filter(|(index, (a, e))| {
                (0..4).any(|c| {
                    let d = (f64::from(a[c]) - f64::from(e[c])).abs();
                    d.is_nan() || d > self.allowed(*index, c)
                })
            })
            .count()
    }
}

/// What the device's reported filtering precision and the GPU's lookup tables may make of the
/// reference `exact` (rendered with `options`), per pixel: the largest difference from it of
/// the reference again with trilinear weights truncated or rounded to `subTexelPrecisionBits`
/// and, for an 8-bit volume, each filtering stage in 8 bits (truncated or rounded, as
/// fixed-point UNORM8 filtering gives it: lavapipe does); with classification through the
/// transfer table (an 8-bit classified volume likewise, stored and filtered in 8 bits); and,
/// with `precomputed_gradients`, gradients interpolated from voxel
/// centres. (`mipmapPrecisionBits` does not enter: every texture has one level.) Under
/// pre-interpolative classification `options.pre_classified` says how the classified voxels
/// are stored. Not modelled: a table or gradient volume stored in 16-bit floats by a device
/// (ours are 32-bit).
pub fn device_allowance(
    ctx: &Context,
    (volume, tf, camera): (&Volume, &TransferFunction, &Camera),
    compositing: Compositing,
    (options, exact): (&ReferenceOptions, &FloatImage),
    precomputed_gradients: bool,
) -> Result<FloatImage> {
    use crate::volume::{WeightPrecision, WeightRounding};
    let bits = ctx.limits().sub_texel_precision_bits;
    let mut allowance = FloatImage::filled(exact.width, exact.height, [0.0; 4]);
    // An 8-bit volume may also be filtered in 8 bits (the format's precision).
    let eight_bit = matches!(volume.data(), crate::volume::VoxelData::U8(_))
        || options.pre_classified == Some(Some(ClassifiedFormat::Rgba8));
    let ways = [WeightRounding::Truncate, WeightRounding::Nearest];
    let stages: &[Option<WeightRounding>] = if eight_bit {
        &[
            None,
            Some(WeightRounding::Truncate),
            Some(WeightRounding::Nearest),
        ]
    } else {
        &[None]
    };
    let roundings = ways
        .into_iter()
        .flat_map(|w| stages.iter().map(move |&s| (w, s)));
    for (rounding, eight_bit_stages) in roundings {
        let emulated = render_reference(
            volume,
            tf,
            camera,
            compositing,
            &ReferenceOptions {
                weight_precision: Some(WeightPrecision {
                    bits,
                    rounding,
                    eight_bit_stages,
                }),
                table_size: Some(crate::transfer::texture::table_size_for(ctx)),
                precomputed_gradients,
                ..options.clone()
            },
        )?;
        raise_to_difference(&mut allowance, &emulated, exact);
    }
    Ok(allowance)
}

/// The longest distance between a method's samples along the scene camera's rays where it is
/// one for the whole view: its step, or for object-aligned slicing the step over the smallest
/// cosine between a ray (the corner and central ones) and the stack's axis.
fn longest_sample_spacing(scene: &Scene, half: DVec3) -> f64 {
    let step = scene.render.sampling.step(half);
    if scene.render.method.row().kind != Kind::Slicer(Planes::ObjectAligned) {
        return step;
    }
    let camera = &scene.camera;
    let axis = crate::render::slicing::stack_axis(camera.frame().forward);
    let (w, h) = (camera.width - 1, camera.height - 1);
    let smallest_cosine = [(0, 0), (w, 0), (0, h), (w, h), (w / 2, h / 2)]
        .into_iter()
        .map(|(x, y)| camera.ray(x, y).direction.normalize()[axis].abs())
        .fold(1.0f64, f64::min);
    step / smallest_cosine.max(1e-3)
}

/// View-aligned slicing's planes are `step` apart along the view direction, so `step / |cos|`
/// along a ray at an angle to it: the reference's segments are cut so for slice3d (whose
/// orthographic rays run along that direction).
fn slicing_axis(scene: &Scene) -> Option<DVec3> {
    let view_aligned = scene.render.method.row().kind == Kind::Slicer(Planes::ViewAligned);
    view_aligned.then(|| scene.camera.frame().forward)
}

/// Where a pixel's ray crosses a feature thinner than the step `h`, what a method may make of
/// it: the field jumps (by half its range or more between two samples `fine` apart: a window
/// with lo = hi, a step in the data) twice within `h`, so that a grid of samples `h` apart
/// misses the sliver between or gives it a whole step. That costs up to one step's opacity of
/// the densest colour, `1 - exp(-kappa_max h)` of the brightest (for MIP and MinIP, the
/// brightest), on those pixels alone.
fn features_thinner_than(scene: &Scene, volume: &Volume, h: f64, fine: f64) -> FloatImage {
    use crate::transfer::{opacity_of_depth, optical_depth_per_unit};
    let camera = &scene.camera;
    let tf = &scene.transfer;
    let brightest = brightest_colour(tf).max(1.0);
    let densest = tf.points().iter().map(|p| p.rgba[3]).fold(0.0, f64::max);
    let weight = if scene.render.compositing.is_extremum() {
        1.0
    } else {
        opacity_of_depth(optical_depth_per_unit(densest) / tf.opacity_unit() * h)
    };
    let half = volume.half_extent();
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    for (index, pixel) in image.pixels.iter_mut().enumerate() {
        let (x, y) = (index as u32 % camera.width, index as u32 / camera.width);
        let ray = camera.ray(x, y);
        let Some((t0, t1)) = intersect_box(&ray, half) else {
            continue;
        };
        let s_at = |t: f64| volume.sample((ray.origin + t * ray.direction + half) / (2.0 * half));
        // At most the reference's own count of segments over the box's diagonal.
        let count = (((t1 - t0) / fine).ceil() as u64).min(MAX_SEGMENTS_PER_RAY as u64);
        let mut previous = s_at(t0);
        let mut last_jump: Option<f64> = None;
        for i in 1..=count {
            let t = (t0 + i as f64 * fine).min(t1);
            let s = s_at(t);
            if (s - previous).abs() >= 0.5 {
                if last_jump.is_some_and(|j| t - j < h) {
                    let colour = weight * brightest;
                    *pixel = [colour, colour, colour, weight].map(|v| v as f32);
                    break;
                }
                last_jump = Some(t);
            }
            previous = s;
        }
    }
    image
}

/// What rounding a ray's entry and exit in f32 costs, per pixel, as opacity: the device finds
/// them `t` along the ray to a few units in the last place of `t` (8 of the span plus the
/// box's diagonal here: every method measures `t` from a point at the box), which moves the
/// optical depth by the extinction there times as much. It matters where the box's faces are
/// not empty (a volume one voxel thick, a rod), on short spans; it is 0 for MIP and MinIP,
/// whose samples do not weigh the span's length.
fn span_ends_in_f32(scene: &Scene, volume: &Volume) -> FloatImage {
    use crate::transfer::optical_depth_per_unit;
    let camera = &scene.camera;
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    if scene.render.compositing.is_extremum() {
        return image;
    }
    let half = volume.half_extent();
    // The methods measure `t` from a point at the box (the sample, the entry, or where the
    // ray crosses the plane through the box's centre), not from a far eye.
    let diagonal = 2.0 * half.length();
    let tf = &scene.transfer;
    // What the opacity weighs: the brightest colour, or what lies behind (at most 1 here).
    let brightest = brightest_colour(tf).max(1.0);
    let extinction = |ray: &Ray, t: f64| {
        let p = ray.origin + t * ray.direction;
        let s = volume.sample((p + half) / (2.0 * half));
        optical_depth_per_unit(tf.evaluate(s)[3]) / tf.opacity_unit()
    };
    for (index, pixel) in image.pixels.iter_mut().enumerate() {
        let (x, y) = (index as u32 % camera.width, index as u32 / camera.width);
        let ray = camera.ray(x, y);
        if let Some((t0, t1)) = intersect_box(&ray, half) {
            let rounding = 8.0 * f64::from(f32::EPSILON) * (t1 - t0 + diagonal);
            let opacity = ((extinction(&ray, t0) + extinction(&ray, t1)) * rounding).min(1.0);
            let colour = opacity * brightest;
            *pixel = [colour, colour, colour, opacity].map(|v| v as f32);
        }
    }
    image
}

impl ErrorBudget {
    /// The budget of `rendered` (a render of `scene` on `ctx`'s device) against `exact`, the
    /// reference rendered with `exact_options`; `reference_with` renders the reference with
    /// other options (the discretisation terms' variants).
    pub fn of_render(
        ctx: &Context,
        (scene, volume): (&Scene, &Volume),
        rendered: &Rendered,
        (exact_options, exact): (&ReferenceOptions, &FloatImage),
        reference_with: &ReferenceWith<'_>,
    ) -> Result<Self> {
        let [sampling, ends, phases, slivers] =
            discretisation_terms(scene, volume, (exact_options, exact), reference_with)?;
        let precomputed = scene
            .shading
            .as_ref()
            .is_some_and(|s| s.gradients == Gradients::Precomputed);
        // The device's variants store classified voxels as the scene's format does.
        let device_options = ReferenceOptions {
            pre_classified: scene.pre_classification()?.map(Some),
            ..exact_options.clone()
        };
        let filtering = device_allowance(
            ctx,
            (volume, &scene.transfer, &scene.camera),
            scene.render.compositing,
            (&device_options, exact),
            precomputed,
        )?;
        let ends_in_f32 = dilate(&span_ends_in_f32(scene, volume));
        let mut per_pixel = FloatImage::filled(exact.width, exact.height, [0.0; 4]);
        let mut varying: Vec<(&'static str, f64)> = Vec::new();
        // Where the device rounds is not where the emulation does, sample by sample: the
        // emulated difference is widened to the pixel's neighbours as the sampling term is.
        let filtering = dilate(&filtering);
        for (term, image) in [
            ("sampling", &sampling),
            ("first and last segments", &ends),
            ("grid phase", &phases),
            ("features thinner than the step", &slivers),
            ("filtering and table", &filtering),
            ("span ends in f32", &ends_in_f32),
        ] {
            let mut largest = 0.0f64;
            for (slot, d) in per_pixel.pixels.iter_mut().zip(&image.pixels) {
                for c in 0..4 {
                    slot[c] += d[c];
                    largest = largest.max(f64::from(d[c]));
                }
            }
            varying.push((term, largest));
        }
        let brightest =
            termination_and_rounding(scene, rendered, exact, &mut per_pixel, &mut varying);
        let uniform = vec![("f32 arithmetic", 1e-5 * brightest)];
        Ok(ErrorBudget {
            per_pixel,
            varying,
            uniform,
        })
    }
}

/// The reference rendered with `options` (the scene's volume, transfer function, camera and
/// compositing).
type ReferenceWith<'a> = dyn Fn(&ReferenceOptions) -> Result<FloatImage> + 'a;

/// The budget's terms for sampling along rays, each per pixel and widened to its neighbours:
/// the discretisation at the method's step, its first and last segments, its grid's phase and
/// features thinner than a step.
fn discretisation_terms(
    scene: &Scene,
    volume: &Volume,
    (exact_options, exact): (&ReferenceOptions, &FloatImage),
    reference_with: &ReferenceWith<'_>,
) -> Result<[FloatImage; 4]> {
    let method_step = longest_sample_spacing(scene, volume.half_extent());
    // The discretisation error at the method's step h, by halving: E(h) ~ 4/3 |R(h) - R(h/2)|
    // for a second-order rule. The render is off the integral by E(h), the reference (whose
    // step is at most h) by at most as much again, and slicing's plane-aligned segments by
    // about as much as a ray's own: 4 |R(h) - R(h/2)|, widened to the pixel's neighbours,
    // where the estimate may vanish by chance.
    let sampled = ReferenceOptions {
        step_axis: slicing_axis(scene),
        ..exact_options.clone()
    };
    let at_step = |step: f64| {
        reference_with(&ReferenceOptions {
            step,
            ..sampled.clone()
        })
    };
    let coarse = if sampled == *exact_options && method_step == exact_options.step {
        exact.clone()
    } else {
        at_step(method_step)?
    };
    let fine = at_step(0.5 * method_step)?;
    let halving = FloatImage {
        pixels: coarse
            .pixels
            .iter()
            .zip(&fine.pixels)
            .map(|(c, f)| std::array::from_fn(|k| 4.0 * (c[k] - f[k]).abs()))
            .collect(),
        ..coarse.clone()
    };
    let sampling = dilate(&halving);
    // The methods sample a ray's first and last segments where their grids of planes or
    // steps fall, not at the segments' middles: a first-order error in the segment's length,
    // which halving does not see where a ray's whole span is one segment (a box thinner than
    // the step, a silhouette). It is at most what moving those samples to either end changes.
    let shifted = |end_shift: f64| {
        reference_with(&ReferenceOptions {
            step: method_step,
            end_shift,
            ..sampled.clone()
        })
    };
    let mut ends = FloatImage::filled(coarse.width, coarse.height, [0.0; 4]);
    for end_shift in [-0.5, 0.5] {
        raise_to_difference(&mut ends, &shifted(end_shift)?, &coarse);
    }
    let ends = dilate(&ends);
    // Nor are the methods' grids where the reference's starts (at each ray's entry): where
    // the field is not smooth (a window with lo = hi, a step in the transfer function), a
    // surface crossed within a step weighs by where the grid falls, first order in the step
    // (smooth fields: the grid's phase moves the result by about the end term above). Bounded
    // by the reference's spread over grids a quarter, a half and three quarters of a step
    // back.
    let mut phases = FloatImage::filled(coarse.width, coarse.height, [0.0; 4]);
    for phase in [0.25, 0.5, 0.75] {
        let moved = reference_with(&ReferenceOptions {
            step: method_step,
            phase,
            ..sampled.clone()
        })?;
        raise_to_difference(&mut phases, &moved, &coarse);
    }
    let phases = dilate(&phases);
    let slivers = dilate(&features_thinner_than(
        scene,
        volume,
        method_step,
        exact_options.step,
    ));
    Ok([sampling, ends, phases, slivers])
}

/// Adds early termination and framebuffer rounding to `per_pixel` (and their largest to
/// `varying`); returns the brightest light a pixel can hold, at least 1.
fn termination_and_rounding(
    scene: &Scene,
    rendered: &Rendered,
    exact: &FloatImage,
    per_pixel: &mut FloatImage,
    varying: &mut Vec<(&'static str, f64)>,
) -> f64 {
    let brightest_colour = brightest_colour(&scene.transfer);
    let brightest_behind = scene
        .opaque
        .iter()
        .flat_map(|q| q.color)
        .chain(scene.render.background)
        .fold(0.0, f64::max);
    let brightest = (brightest_colour + brightest_behind).max(1.0);
    let threshold = scene.render.early_termination;
    // A ray stops early only where its opacity reaches the threshold; it then drops the rest
    // of the ray, at most (1 - threshold) of the brightest colour plus what is behind.
    let row = rendered.method.row();
    let termination = dropped_by_termination(row, scene.render.compositing, threshold, brightest);
    // Each blend into the framebuffer rounds to half a unit in the last place of the value
    // (float formats: relative; rgba8: absolute). The rounding errors of many blends are
    // independent in sign: three standard deviations of their sum, 3 sqrt(n) of them.
    let format = scene.render.framebuffer;
    let blends = f64::from(rendered.slices.unwrap_or(1) + 1);
    let (mut largest_termination, mut largest_rounding) = (0.0f64, 0.0f64);
    for (slot, e) in per_pixel.pixels.iter_mut().zip(&exact.pixels) {
        // Where the render's opacity, within what the other terms allow it, may reach it.
        let stops = termination > 0.0 && f64::from(e[3] + slot[3]) + 1e-3 >= threshold;
        let term = if stops { termination } else { 0.0 };
        largest_termination = largest_termination.max(term);
        for c in 0..4 {
            let value = f64::from(e[c].abs()).max(2.0f64.powi(-14));
            let rounding = 3.0 * blends.sqrt() * rounding_per_blend(format, value);
            largest_rounding = largest_rounding.max(rounding);
            slot[c] += (term + rounding) as f32;
        }
    }
    varying.push(("early termination", largest_termination));
    varying.push(("framebuffer rounding", largest_rounding));
    brightest
}

/// The largest colour channel among `tf`'s points (so anywhere, piecewise linear as it is).
fn brightest_colour(tf: &TransferFunction) -> f64 {
    tf.points()
        .iter()
        .flat_map(|p| p.rgba[..3].to_vec())
        .fold(0.0, f64::max)
}

/// Raises `bound`, per pixel and channel, to `|a - b|` where that is more.
fn raise_to_difference(bound: &mut FloatImage, a: &FloatImage, b: &FloatImage) {
    for ((slot, x), y) in bound.pixels.iter_mut().zip(&a.pixels).zip(&b.pixels) {
        for c in 0..4 {
            slot[c] = slot[c].max((x[c] - y[c]).abs());
        }
    }
}

/// Each pixel's largest value over its 3x3 neighbourhood, per channel.
fn dilate(image: &FloatImage) -> FloatImage {
    let (w, h) = (image.width as i64, image.height as i64);
    let at = |x: i64, y: i64| image.pixels[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
    let pixels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let mut best = [0.0f32; 4];
            for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
                let p = at(x + dx, y + dy);
                for c in 0..4 {
                    best[c] = best[c].max(p[c]);
                }
            }
            best
        })
        .collect();
    FloatImage {
        pixels,
        ..image.clone()
    }
}

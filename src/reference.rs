//! The CPU reference renderer: docs/MODEL.md §3's integral evaluated in f64, ray by ray, with exact
//! per-segment opacity. Every GPU method is measured against it, so it favours being obviously
//! right over being fast: no lookup tables, no early termination short of `T = 0`, and the
//! ray's span in the box is covered exactly (the last segment is clipped, not rounded).
//!
//! Within a segment the scalar is taken as constant (its value at the midpoint); the only
//! error is that midpoint rule, which vanishes as `step` shrinks.

use glam::DVec3;
use rayon::prelude::*;

use crate::camera::{intersect_box, Camera, Ray};
use crate::error::{Error, Result};
use crate::model::{pre_with_extremum, ClassifiedFormat, Compositing, ShadingModel, ShadowLight};
use crate::opaque::{nearest_hit, OpaqueQuad};
use crate::output::FloatImage;
use crate::transfer::{opacity_of_depth, optical_depth_per_unit, TransferFunction};
use crate::volume::{Volume, WeightPrecision};

/// The largest image side the reference renders (matches the scene file's limit).
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// The most segments a ray through the whole box may need; a smaller `step` is refused rather
/// than left to run for hours.
pub const MAX_SEGMENTS_PER_RAY: f64 = (1u64 << 24) as f64;

/// docs/MODEL.md §5's gradient of `s` at texture coordinate `t`: central differences one voxel either
/// side in texture space, divided by the physical distance between them.
pub fn gradient(volume: &Volume, t: DVec3) -> DVec3 {
    gradient_with(volume, t, None)
}

/// [`gradient`] with the device filtering `precision` of [`Volume::sample_with`].
pub fn gradient_with(volume: &Volume, t: DVec3, precision: Option<WeightPrecision>) -> DVec3 {
    let dims = volume.dims();
    let spacing = volume.spacing();
    let axis = |a: usize| {
        let mut offset = DVec3::ZERO;
        offset[a] = 1.0 / f64::from(dims[a]);
        (volume.sample_with(t + offset, precision) - volume.sample_with(t - offset, precision))
            / (2.0 * spacing[a])
    };
    DVec3::new(axis(0), axis(1), axis(2))
}

/// [`gradient`] as a precomputed gradient volume gives it: central differences at the voxel
/// centres, interpolated trilinearly (with the weights rounded as `precision` says), as
/// `shaders/gradient/gradient.comp` stores them and a sampler reads them back.
pub fn precomputed_gradient(
    volume: &Volume,
    t: DVec3,
    precision: Option<WeightPrecision>,
) -> DVec3 {
    let dims = volume.dims();
    let at = |i: u32, j: u32, k: u32| {
        let centre = DVec3::new(
            (f64::from(i) + 0.5) / f64::from(dims[0]),
            (f64::from(j) + 0.5) / f64::from(dims[1]),
            (f64::from(k) + 0.5) / f64::from(dims[2]),
        );
        gradient_with(volume, centre, precision)
    };
    crate::volume::trilinear(dims, t, precision, at, |a, b, w| a + (b - a) * w)
}

/// The transfer function at `s`: itself, or as a table of `table` entries filtered with
/// `precision` (see [`ReferenceOptions::table_size`]).
fn classify(
    tf: &TransferFunction,
    s: f64,
    table: Option<u32>,
    precision: Option<WeightPrecision>,
) -> [f64; 4] {
    match table {
        Some(entries) => tf.evaluate_table(s, entries, precision),
        None => tf.evaluate(s),
    }
}

/// Pre-interpolative classification (docs/MODEL.md §3): every voxel's windowed value through
/// the transfer function (or its table), premultiplied `(a r, a g, a b, a)` and, for a
/// device's variant, rounded as `stored` keeps it; the four channels are reconstructed
/// trilinearly at `t`, and the sample is `(rgb / a, a)` (0 where `a = 0`).
fn classify_pre(
    volume: &Volume,
    tf: &TransferFunction,
    t: DVec3,
    (table, precision): (Option<u32>, Option<WeightPrecision>),
    stored: Option<ClassifiedFormat>,
) -> [f64; 4] {
    let [nx, ny, _] = volume.dims().map(|n| n as usize);
    // An 8-bit classified volume is stored, and may be filtered stage by stage, in 8 bits
    // (fixed-point UNORM8, rounded or truncated as `precision` says, as for 8-bit volumes).
    let eight_bit = precision
        .and_then(|p| p.eight_bit_stages)
        .filter(|_| stored == Some(ClassifiedFormat::Rgba8));
    let quantise = |x: f64| match eight_bit {
        Some(crate::volume::WeightRounding::Truncate) => {
            (x.clamp(0.0, 1.0) * 255.0).floor() / 255.0
        }
        Some(crate::volume::WeightRounding::Nearest) => (x.clamp(0.0, 1.0) * 255.0).round() / 255.0,
        None => x,
    };
    let at = |i: u32, j: u32, k: u32| {
        let index = i as usize + nx * (j as usize + ny * k as usize);
        let s = volume.scalar_at(index);
        let [r, g, b, a] = classify(tf, s, table, precision);
        let premultiplied = [a * r, a * g, a * b, a];
        match (stored, eight_bit) {
            (Some(_), Some(_)) => premultiplied.map(quantise),
            (Some(format), None) => premultiplied.map(|x| format.store(x)),
            (None, _) => premultiplied,
        }
    };
    let lerp = |x: [f64; 4], y: [f64; 4], w: f64| {
        std::array::from_fn(|c| quantise(x[c] + (y[c] - x[c]) * w))
    };
    let [r, g, b, a] = crate::volume::trilinear(volume.dims(), t, precision, at, lerp);
    if a > 0.0 {
        [r / a, g / a, b / a, a.min(1.0)]
    } else {
        [0.0; 4]
    }
}

/// Parameters of a reference render.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceOptions {
    /// Segment length along the ray, in box units.
    pub step: f64,
    /// Colour behind the volume.
    pub background: [f64; 3],
    /// Blinn-Phong shading (docs/MODEL.md §5) of emission-absorption samples; `None`: unshaded.
    pub shading: Option<ShadingModel>,
    /// Shadows from a directional light (docs/MODEL.md §6): a shadow ray marched from every sample
    /// towards the light with the same step; `None`: no shadows.
    pub shadow: Option<ShadowLight>,
    /// Opaque quads (docs/MODEL.md §9): each ray stops at the nearest it meets, whose colour
    /// stands in for the background there.
    pub opaque: Vec<OpaqueQuad>,
    /// Filtering as a device of this precision filters (`None`: exact): not the model, but
    /// what a device's documented precision may make of it (`testing`'s error budget).
    pub weight_precision: Option<WeightPrecision>,
    /// Classify through a lookup table of this many entries as the GPU does (`None`: the
    /// transfer function itself): again what a renderer's approximation makes of the model.
    pub table_size: Option<u32>,
    /// Shade with gradients as a precomputed gradient volume gives them
    /// ([`precomputed_gradient`]) instead of at the sample.
    pub precomputed_gradients: bool,
    /// Pre-interpolative classification (docs/MODEL.md §3) instead of post: `Some(None)`
    /// exactly, `Some(Some(format))` with the classified voxels rounded as `format` stores
    /// them (a device's variant). MIP and MinIP refuse it.
    pub pre_classified: Option<Option<ClassifiedFormat>>,
    /// Where a ray's first and last segments are sampled, from their midpoint as a fraction
    /// of their length: -0.5 at their near ends, 0.5 at their far ends, 0 (the model's
    /// midpoint rule) between. Again not the model: the methods place those samples on a grid
    /// of planes or steps, not at the segments' middles, and `testing`'s budget bounds what
    /// that costs by moving them to either end.
    pub end_shift: f64,
    /// Segments as a slicer's planes perpendicular to this unit axis cut the ray: `step`
    /// apart along the axis, so `step / |cos|` along a ray at an angle to it (`None`: `step`
    /// along every ray). Not the model either: what slicing's spacing is along its rays, for
    /// `testing`'s budget.
    pub step_axis: Option<DVec3>,
    /// The segments' grid moved back along each ray by this fraction of a step, in [0, 1):
    /// the first segment is `(1 - phase) step` long, the others as before. Not the model: the
    /// methods' planes and steps fall where their geometry puts them, not at each ray's entry,
    /// which `testing`'s budget bounds by moving the grid.
    pub phase: f64,
}

impl Default for ReferenceOptions {
    /// docs/MODEL.md §8's default sampling distance (1/256) on black.
    fn default() -> Self {
        Self {
            step: 1.0 / 256.0,
            background: [0.0; 3],
            shading: None,
            shadow: None,
            opaque: Vec::new(),
            weight_precision: None,
            table_size: None,
            precomputed_gradients: false,
            pre_classified: None,
            end_shift: 0.0,
            step_axis: None,
            phase: 0.0,
        }
    }
}

impl ReferenceOptions {
    /// Checks that `step` is positive and finite, `background` finite, `end_shift` within
    /// [-0.5, 0.5] and `step_axis` of unit length.
    pub fn validate(&self) -> Result<()> {
        if !(self.step > 0.0 && self.step.is_finite()) {
            return Err(Error::invalid(format!(
                "reference step {} must be positive and finite",
                self.step
            )));
        }
        if self.step_axis.is_some_and(|axis| !axis.is_normalized()) {
            return Err(Error::invalid("reference step_axis must be a unit vector"));
        }
        if !(0.0..1.0).contains(&self.phase) {
            return Err(Error::invalid(format!(
                "reference phase {} must lie in [0, 1)",
                self.phase
            )));
        }
        if !(-0.5..=0.5).contains(&self.end_shift) {
            return Err(Error::invalid(format!(
                "reference end_shift {} must lie in [-0.5, 0.5]",
                self.end_shift
            )));
        }
        if !self.background.iter().all(|c| c.is_finite()) {
            return Err(Error::invalid(format!(
                "background {:?} must be finite",
                self.background
            )));
        }
        Ok(())
    }
}

/// Renders the whole image, one rayon task per row. Returns RGBA with alpha `1 - T`.
pub fn render_reference(
    volume: &Volume,
    tf: &TransferFunction,
    camera: &Camera,
    compositing: Compositing,
    options: &ReferenceOptions,
) -> Result<FloatImage> {
    options.validate()?;
    camera.validate()?;
    if options.pre_classified.is_some() && compositing.is_extremum() {
        return Err(pre_with_extremum(compositing));
    }
    if camera.width > MAX_IMAGE_SIDE || camera.height > MAX_IMAGE_SIDE {
        return Err(Error::invalid(format!(
            "image size {}x{} exceeds {MAX_IMAGE_SIDE} on a side",
            camera.width, camera.height
        )));
    }
    let diagonal = 2.0 * volume.half_extent().length();
    if diagonal / options.step > MAX_SEGMENTS_PER_RAY {
        return Err(Error::invalid(format!(
            "reference step {} is too small: a ray could need more than {MAX_SEGMENTS_PER_RAY} segments",
            options.step
        )));
    }
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    image
        .pixels
        .par_chunks_mut(camera.width as usize)
        .enumerate()
        .for_each(|(py, row)| {
            for (px, pixel) in row.iter_mut().enumerate() {
                // Both fit in u32: the row count and length come from the camera's u32 size.
                let ray = camera.ray(px as u32, py as u32);
                *pixel = trace_ray(volume, tf, &ray, compositing, options).map(|v| v as f32);
            }
        });
    Ok(image)
}

/// One pixel: RGBA of `ray` through the volume's box, alpha `1 - T` (for MIP/MinIP, `a(s)`);
/// where the ray meets an opaque quad, the integral stops there, the quad's colour takes the
/// background's place and alpha is 1 (docs/MODEL.md §9).
///
/// `options` should have passed [`ReferenceOptions::validate`] ([`render_reference`] sees to
/// it); with a step that is not positive and finite the result is NaN.
pub fn trace_ray(
    volume: &Volume,
    tf: &TransferFunction,
    ray: &Ray,
    compositing: Compositing,
    options: &ReferenceOptions,
) -> [f64; 4] {
    if !(options.step > 0.0 && options.step.is_finite()) {
        return [f64::NAN; 4];
    }
    let hit = nearest_hit(&options.opaque, ray);
    let (background, covered) = match hit {
        Some((_, colour)) => (colour, true),
        None => (DVec3::from_array(options.background), false),
    };
    let with_alpha = |rgb: DVec3, alpha: f64| {
        let alpha = if covered { 1.0 } else { alpha };
        [rgb.x, rgb.y, rgb.z, alpha]
    };
    let half = volume.half_extent();
    let span = intersect_box(ray, half)
        .map(|(t0, t1)| (t0, hit.map_or(t1, |(t, _)| t1.min(t))))
        .filter(|(t0, t1)| t0 < t1);
    let Some((t0, t1)) = span else {
        return with_alpha(background, 0.0);
    };
    let march = March {
        volume,
        ray,
        half,
        t0,
        t1,
        // A ray within 1e-6 of the planes meets them a million steps apart: one segment.
        step: options.step_axis.map_or(options.step, |axis| {
            options.step / ray.direction.normalize().dot(axis).abs().max(1e-6)
        }),
        light_step: options.step,
        shading: options.shading,
        shadow: options.shadow,
        precision: options.weight_precision,
        table: options.table_size,
        precomputed_gradients: options.precomputed_gradients,
        pre_classified: options.pre_classified,
        end_shift: options.end_shift,
        phase: options.phase,
    };
    match compositing {
        Compositing::Under | Compositing::Over => {
            let (colour, transmittance) = march.emission_absorption(tf);
            with_alpha(colour + transmittance * background, 1.0 - transmittance)
        }
        Compositing::XRay => {
            let depth = march.optical_depth(tf);
            with_alpha((-depth).exp() * background, opacity_of_depth(depth))
        }
        Compositing::Mip | Compositing::MinIp => {
            let s = march.extreme(compositing == Compositing::Mip);
            let [r, g, b, a] = classify(tf, s, options.table_size, options.weight_precision);
            with_alpha(a * DVec3::new(r, g, b) + (1.0 - a) * background, a)
        }
    }
}

/// A ray's span `[t0, t1]` inside the box, cut into segments of length `step`.
struct March<'a> {
    volume: &'a Volume,
    ray: &'a Ray,
    half: DVec3,
    t0: f64,
    t1: f64,
    step: f64,
    /// The step of shadow rays towards the light (not slicing's planes).
    light_step: f64,
    shading: Option<ShadingModel>,
    shadow: Option<ShadowLight>,
    precision: Option<WeightPrecision>,
    table: Option<u32>,
    precomputed_gradients: bool,
    pre_classified: Option<Option<ClassifiedFormat>>,
    end_shift: f64,
    phase: f64,
}

impl March<'_> {
    /// The sample at distance `t` along the ray through the transfer function: after
    /// interpolation, or reconstructed from the classified voxels.
    fn classify_at(&self, tf: &TransferFunction, t: f64) -> [f64; 4] {
        match self.pre_classified {
            None => classify(tf, self.sample(t), self.table, self.precision),
            Some(stored) => {
                let p = self.ray.origin + t * self.ray.direction;
                let texture = (p + self.half) / (2.0 * self.half);
                classify_pre(
                    self.volume,
                    tf,
                    texture,
                    (self.table, self.precision),
                    stored,
                )
            }
        }
    }

    /// The gradient at texture coordinate `t`, as this march's options say.
    fn gradient(&self, t: DVec3) -> DVec3 {
        if self.precomputed_gradients {
            precomputed_gradient(self.volume, t, self.precision)
        } else {
            gradient_with(self.volume, t, self.precision)
        }
    }

    /// Scalar at distance `t` along the ray.
    #[inline]
    fn sample(&self, t: f64) -> f64 {
        let p = self.ray.origin + t * self.ray.direction;
        self.volume
            .sample_with((p + self.half) / (2.0 * self.half), self.precision)
    }

    /// Number of segments; the last one ends exactly at `t1`.
    fn segments(&self) -> u64 {
        // A finite, positive step over a span below the box diagonal: the cast cannot saturate
        // (render_reference bounds the count over the diagonal).
        // No span is longer than the box's diagonal, however its ends rounded.
        let span = (self.t1 - self.t0).min(2.0 * self.half.length());
        (span / self.step + self.phase).ceil().max(1.0) as u64
    }

    /// Segment `i` as `(start, end)`, clipped to `t0` and `t1`. Positions are computed from
    /// `t0` by multiplication so that rounding does not accumulate over thousands of steps.
    #[inline]
    fn segment(&self, i: u64, count: u64) -> (f64, f64) {
        let at = |k: u64| self.t0 + (k as f64 - self.phase) * self.step;
        let start = if i == 0 { self.t0 } else { at(i) };
        let end = if i + 1 == count {
            self.t1
        } else {
            at(i + 1).min(self.t1)
        };
        (start.min(self.t1), end)
    }

    /// Where segment `i` of `count`, `[start, end]`, is sampled: its midpoint, or for the
    /// first and last, moved by `end_shift` of its length.
    #[inline]
    fn sample_point(&self, i: u64, count: u64, (start, end): (f64, f64)) -> f64 {
        let shift = if i == 0 || i + 1 == count {
            self.end_shift
        } else {
            0.0
        };
        start + (0.5 + shift) * (end - start)
    }

    /// `(C, T)` of the emission-absorption integral, front to back.
    fn emission_absorption(&self, tf: &TransferFunction) -> (DVec3, f64) {
        let unit = tf.opacity_unit();
        let mut colour = DVec3::ZERO;
        let mut transmittance = 1.0f64;
        let count = self.segments();
        for i in 0..count {
            let (start, end) = self.segment(i, count);
            let length = end - start;
            if length <= 0.0 {
                continue;
            }
            let middle = self.sample_point(i, count, (start, end));
            let [r, g, b, a] = self.classify_at(tf, middle);
            if a <= 0.0 {
                continue;
            }
            let mut rgb = DVec3::new(r, g, b);
            let p = self.ray.origin + middle * self.ray.direction;
            let t = (p + self.half) / (2.0 * self.half);
            // Towards the eye: back along the ray, for perspective and orthographic alike.
            let towards_eye = -self.ray.direction;
            if let Some(light) = &self.shadow {
                let arriving = light.color * self.transmittance_towards_light(tf, p, light);
                let shading = self
                    .shading
                    .as_ref()
                    .map(|m| (m, self.gradient(t), towards_eye));
                rgb = light.light(rgb, arriving, shading);
            } else if let Some(model) = &self.shading {
                rgb = model.shade(rgb, self.gradient(t), towards_eye);
            }
            // a = 1 gives depth = inf: opacity 1 and exp(-inf) = 0, no NaN.
            let depth = optical_depth_per_unit(a) / unit * length;
            let opacity = opacity_of_depth(depth);
            colour += transmittance * opacity * rgb;
            transmittance *= (-depth).exp();
            if transmittance == 0.0 {
                break;
            }
        }
        (colour, transmittance)
    }

    /// `exp(-integral kappa)` from `p` towards the light to the box's exit (docs/MODEL.md §6).
    fn transmittance_towards_light(
        &self,
        tf: &TransferFunction,
        p: DVec3,
        light: &ShadowLight,
    ) -> f64 {
        let ray = Ray {
            origin: p,
            direction: -light.light_dir,
        };
        let Some((t0, t1)) = intersect_box(&ray, self.half) else {
            return 1.0;
        };
        let march = March {
            volume: self.volume,
            ray: &ray,
            half: self.half,
            t0,
            t1,
            step: self.light_step,
            light_step: self.light_step,
            shading: None,
            shadow: None,
            precision: self.precision,
            table: self.table,
            precomputed_gradients: self.precomputed_gradients,
            pre_classified: self.pre_classified,
            end_shift: 0.0,
            phase: 0.0,
        };
        (-march.optical_depth(tf)).exp()
    }

    /// `integral kappa` over the span.
    fn optical_depth(&self, tf: &TransferFunction) -> f64 {
        let count = self.segments();
        let mut depth = 0.0f64;
        for i in 0..count {
            let (start, end) = self.segment(i, count);
            let length = end - start;
            if length <= 0.0 {
                continue;
            }
            let [_, _, _, a] = self.classify_at(tf, self.sample_point(i, count, (start, end)));
            depth += optical_depth_per_unit(a) / tf.opacity_unit() * length;
            if depth == f64::INFINITY {
                break;
            }
        }
        depth
    }

    /// The largest (`max`) or smallest scalar along the span, sampled at every segment's ends
    /// and midpoint so that extremes at the box faces count.
    fn extreme(&self, max: bool) -> f64 {
        let pick = |a: f64, b: f64| if max { a.max(b) } else { a.min(b) };
        let count = self.segments();
        let mut best = self.sample(self.t0);
        for i in 0..count {
            let (start, end) = self.segment(i, count);
            best = pick(best, self.sample(0.5 * (start + end)));
            best = pick(best, self.sample(end));
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Projection;
    use crate::volume::synthetic::{generate, Synthetic};

    const BG: [f64; 3] = [0.2, 0.4, 0.9];

    fn constant_tf(rgba: [f64; 4], unit: f64) -> Result<TransferFunction> {
        let [r, g, b, a] = rgba;
        TransferFunction::from_rows(&[[0.0, r, g, b, a], [1.0, r, g, b, a]], unit)
    }

    fn ortho_camera(eye: DVec3, target: DVec3, size: u32) -> Camera {
        Camera {
            eye,
            target,
            up: DVec3::Y,
            projection: Projection::Orthographic { height: 1.2 },
            width: size,
            height: size,
        }
    }

    fn options(step: f64) -> ReferenceOptions {
        ReferenceOptions {
            step,
            background: BG,
            shading: None,
            shadow: None,
            opaque: Vec::new(),
            weight_precision: None,
            table_size: None,
            precomputed_gradients: false,
            pre_classified: None,
            end_shift: 0.0,
            step_axis: None,
            phase: 0.0,
        }
    }

    /// `c (1 - e^{-kappa L}) + e^{-kappa L} bg` and alpha `1 - e^{-kappa L}`.
    fn closed_form(rgba: [f64; 4], unit: f64, length: f64) -> [f64; 4] {
        let kappa = -(1.0 - rgba[3]).ln() / unit;
        let t = (-kappa * length).exp();
        [
            rgba[0] * (1.0 - t) + t * BG[0],
            rgba[1] * (1.0 - t) + t * BG[1],
            rgba[2] * (1.0 - t) + t * BG[2],
            1.0 - t,
        ]
    }

    fn assert_close(actual: [f64; 4], expected: [f64; 4], tolerance: f64) {
        for c in 0..4 {
            assert!(
                (actual[c] - expected[c]).abs() < tolerance,
                "channel {c}: {actual:?} vs {expected:?}"
            );
        }
    }

    #[test]
    fn compositing_names_round_trip() {
        for mode in Compositing::ALL {
            assert_eq!(mode.name().parse::<Compositing>().ok(), Some(mode));
        }
        assert!(matches!(
            "add".parse::<Compositing>(),
            Err(Error::Invalid(m)) if m.contains("xray")
        ));
    }

    #[test]
    fn uniform_axis_aligned_matches_closed_form() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [8, 8, 8])?;
        let rgba = [0.9, 0.5, 0.1, 0.02];
        let unit = 1.0 / 256.0;
        let tf = constant_tf(rgba, unit)?;
        let ray = Ray {
            origin: DVec3::new(0.1, -0.2, 3.0),
            direction: DVec3::NEG_Z,
        };
        // A step that does not divide the length: the clipped last segment must be exact.
        for compositing in [Compositing::Under, Compositing::Over] {
            let pixel = trace_ray(&volume, &tf, &ray, compositing, &options(0.013));
            assert_close(pixel, closed_form(rgba, unit, 1.0), 1e-9);
        }
        Ok(())
    }

    #[test]
    fn uniform_oblique_matches_closed_form() -> Result<()> {
        // Non-cubic box: h = (0.5, 0.25, 0.375).
        let volume = generate(Synthetic::Uniform, [8, 4, 6])?;
        let rgba = [0.3, 0.7, 0.6, 0.05];
        let unit = 0.01;
        let tf = constant_tf(rgba, unit)?;
        let origin = DVec3::new(-2.0, -1.1, -1.7);
        let ray = Ray {
            origin,
            direction: (DVec3::new(0.05, 0.02, 0.03) - origin).normalize(),
        };
        let half = volume.half_extent();
        let (t0, t1) = intersect_box(&ray, half).ok_or_else(|| Error::invalid("miss"))?;
        let pixel = trace_ray(&volume, &tf, &ray, Compositing::Under, &options(0.0071));
        assert_close(pixel, closed_form(rgba, unit, t1 - t0), 1e-9);
        // The whole image agrees too (f32 storage): a pixel through the middle.
        let camera = ortho_camera(origin, DVec3::new(0.05, 0.02, 0.03), 9);
        let image = render_reference(&volume, &tf, &camera, Compositing::Under, &options(0.0071))?;
        let centre = image.get(4, 4);
        let expected = closed_form(rgba, unit, t1 - t0);
        for c in 0..4 {
            assert!((f64::from(centre[c]) - expected[c]).abs() < 1e-6);
        }
        Ok(())
    }

    #[test]
    fn opaque_tf_gives_colour_without_nan() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [4, 4, 4])?;
        let tf = constant_tf([0.25, 0.5, 0.75, 1.0], 1.0 / 256.0)?;
        let ray = Ray {
            origin: DVec3::new(0.0, 0.0, 2.0),
            direction: DVec3::NEG_Z,
        };
        for compositing in [Compositing::Under, Compositing::XRay] {
            let pixel = trace_ray(&volume, &tf, &ray, compositing, &options(0.01));
            assert!(pixel.iter().all(|v| v.is_finite()), "{pixel:?}");
            assert_eq!(pixel[3], 1.0);
        }
        let pixel = trace_ray(&volume, &tf, &ray, Compositing::Under, &options(0.01));
        assert_close(pixel, [0.25, 0.5, 0.75, 1.0], 1e-12);
        Ok(())
    }

    #[test]
    fn xray_matches_closed_form() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [8, 8, 8])?;
        let rgba = [1.0, 0.0, 0.0, 0.01];
        let unit = 1.0 / 256.0;
        let tf = constant_tf(rgba, unit)?;
        let ray = Ray {
            origin: DVec3::new(3.0, 0.2, 0.1),
            direction: DVec3::NEG_X,
        };
        let pixel = trace_ray(&volume, &tf, &ray, Compositing::XRay, &options(0.017));
        let t = (-(-(1.0 - rgba[3]).ln() / unit)).exp();
        assert_close(pixel, [BG[0] * t, BG[1] * t, BG[2] * t, 1.0 - t], 1e-9);
        Ok(())
    }

    #[test]
    fn mip_of_sphere_at_centre_pixel() -> Result<()> {
        // Odd size: the centre voxel holds the peak 1 exactly at the origin.
        let volume = generate(Synthetic::Sphere, [33, 33, 33])?;
        let tf = TransferFunction::from_rows(
            &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.25, 0.8]],
            1.0 / 256.0,
        )?;
        let camera = ortho_camera(DVec3::new(0.0, 0.0, 2.0), DVec3::ZERO, 5);
        let image = render_reference(&volume, &tf, &camera, Compositing::Mip, &options(1e-3))?;
        let pixel = image.get(2, 2).map(f64::from);
        let expected = [
            0.8 + 0.2 * BG[0],
            0.8 * 0.5 + 0.2 * BG[1],
            0.8 * 0.25 + 0.2 * BG[2],
            0.8,
        ];
        assert_close(pixel, expected, 1e-5);
        // MinIP along the same ray: the smallest value is at the faces, where clamp-to-edge
        // holds the outermost voxel's s = 1 - (0.5 - 0.5/33)/0.5 = 1/33.
        let min = render_reference(&volume, &tf, &camera, Compositing::MinIp, &options(1e-3))?;
        let s = 1.0 / 33.0;
        let a = 0.8 * s;
        let expected = [
            a * s + (1.0 - a) * BG[0],
            a * s * 0.5 + (1.0 - a) * BG[1],
            a * s * 0.25 + (1.0 - a) * BG[2],
            a,
        ];
        assert_close(min.get(2, 2).map(f64::from), expected, 1e-6);
        Ok(())
    }

    #[test]
    fn missing_rays_show_background() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [4, 4, 4])?;
        let tf = constant_tf([1.0, 1.0, 1.0, 0.5], 1.0 / 256.0)?;
        let ray = Ray {
            origin: DVec3::new(2.0, 0.0, 2.0),
            direction: DVec3::NEG_Z,
        };
        for mode in Compositing::ALL {
            let pixel = trace_ray(&volume, &tf, &ray, mode, &options(0.01));
            assert_eq!(pixel, [BG[0], BG[1], BG[2], 0.0], "{mode}");
        }
        Ok(())
    }

    #[test]
    fn camera_inside_box_integrates_from_eye() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [8, 8, 8])?;
        let rgba = [0.5, 0.5, 0.5, 0.03];
        let unit = 1.0 / 256.0;
        let tf = constant_tf(rgba, unit)?;
        let camera = Camera {
            eye: DVec3::new(0.0, 0.0, 0.2),
            target: DVec3::new(0.0, 0.0, -1.0),
            up: DVec3::Y,
            projection: Projection::Perspective { fov_y: 30.0 },
            width: 4,
            height: 4,
        };
        let ray = camera.ray(1, 2);
        let (t0, t1) =
            intersect_box(&ray, volume.half_extent()).ok_or_else(|| Error::invalid("miss"))?;
        assert_eq!(t0, 0.0);
        let pixel = trace_ray(&volume, &tf, &ray, Compositing::Under, &options(0.003));
        assert_close(pixel, closed_form(rgba, unit, t1), 1e-9);
        Ok(())
    }

    #[test]
    fn opacity_correction_makes_step_nearly_irrelevant() -> Result<()> {
        // Opacity correction: halving the step on a smooth volume barely changes the image.
        let volume = generate(Synthetic::Sphere, [16, 16, 16])?;
        let tf = TransferFunction::from_rows(
            &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0, 0.1]],
            1.0 / 256.0,
        )?;
        let ray = Ray {
            origin: DVec3::new(0.05, 0.03, 2.0),
            direction: DVec3::NEG_Z,
        };
        let coarse = trace_ray(
            &volume,
            &tf,
            &ray,
            Compositing::Under,
            &options(1.0 / 128.0),
        );
        let fine = trace_ray(
            &volume,
            &tf,
            &ray,
            Compositing::Under,
            &options(1.0 / 1024.0),
        );
        assert_close(coarse, fine, 2e-3);
        Ok(())
    }

    /// The budget's variants of the sampling (a moved grid, end samples moved within their
    /// segments, segments cut by planes across an axis) leave a constant medium exact: each
    /// still tiles the span.
    #[test]
    fn the_sampling_variants_tile_the_span() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [4, 4, 4])?;
        let tf = constant_tf([1.0, 0.5, 0.25, 0.3], 1.0 / 256.0)?;
        let camera = Camera {
            projection: Projection::Perspective { fov_y: 40.0 },
            ..ortho_camera(DVec3::new(0.7, 0.4, 2.5), DVec3::ZERO, 8)
        };
        let plain = render_reference(&volume, &tf, &camera, Compositing::Under, &options(0.1))?;
        for variant in [
            ReferenceOptions {
                phase: 0.5,
                ..options(0.1)
            },
            ReferenceOptions {
                phase: 0.9,
                end_shift: -0.5,
                ..options(0.1)
            },
            ReferenceOptions {
                step_axis: Some(DVec3::new(0.6, 0.0, 0.8)),
                end_shift: 0.5,
                ..options(0.1)
            },
        ] {
            let moved = render_reference(&volume, &tf, &camera, Compositing::Under, &variant)?;
            for (m, p) in moved.pixels.iter().zip(&plain.pixels) {
                assert_close(m.map(f64::from), p.map(f64::from), 1e-6);
            }
        }
        Ok(())
    }

    #[test]
    fn rejects_invalid_options_and_camera() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [4, 4, 4])?;
        let tf = constant_tf([1.0, 1.0, 1.0, 0.5], 1.0 / 256.0)?;
        let camera = ortho_camera(DVec3::new(0.0, 0.0, 2.0), DVec3::ZERO, 4);
        for step in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-12] {
            let result =
                render_reference(&volume, &tf, &camera, Compositing::Under, &options(step));
            assert!(matches!(result, Err(Error::Invalid(_))), "step {step}");
        }
        let bad_bg = ReferenceOptions {
            step: 0.01,
            background: [0.0, f64::NAN, 0.0],
            shading: None,
            shadow: None,
            opaque: Vec::new(),
            weight_precision: None,
            table_size: None,
            precomputed_gradients: false,
            pre_classified: None,
            end_shift: 0.0,
            step_axis: None,
            phase: 0.0,
        };
        assert!(render_reference(&volume, &tf, &camera, Compositing::Under, &bad_bg).is_err());
        for bad in [
            ReferenceOptions {
                phase: 1.0,
                ..options(0.01)
            },
            ReferenceOptions {
                end_shift: 0.6,
                ..options(0.01)
            },
            ReferenceOptions {
                step_axis: Some(DVec3::new(1.0, 1.0, 0.0)),
                ..options(0.01)
            },
        ] {
            let result = render_reference(&volume, &tf, &camera, Compositing::Under, &bad);
            assert!(matches!(result, Err(Error::Invalid(_))), "{bad:?}");
        }
        let bad_camera = Camera {
            target: camera.eye,
            ..camera
        };
        assert!(matches!(
            render_reference(
                &volume,
                &tf,
                &bad_camera,
                Compositing::Under,
                &options(0.01)
            ),
            Err(Error::Invalid(_))
        ));
        // trace_ray itself does not loop forever on a bad step.
        let ray = camera.ray(2, 2);
        assert!(trace_ray(&volume, &tf, &ray, Compositing::Under, &options(0.0))[0].is_nan());
        Ok(())
    }
}

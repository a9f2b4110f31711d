//! The 1D transfer function of docs/MODEL.md §2: piecewise-linear RGBA over control points, where `a` is
//! the opacity of a slab `opacity_unit` thick. The GPU lookup table lives in [`texture`].

pub mod classified;
pub mod preintegrated;
pub mod step_table;
mod table_build;
pub mod texture;

use std::ops::Range;

use crate::error::{Error, Result};
use crate::vulkan::interface::gpu_block;

gpu_block! {
    /// The push constants the transfer table's compute passes share
    /// (`shaders/classify/*.comp`): four parameters, each shader's own.
    pub(crate) struct ParamsPush {
        pub(crate) params: [f32; 4],
    }
}

/// The classification passes' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::vulkan::voxel_pass::VoxelPass;
    vec![
        VoxelPass::interface::<ParamsPush>(classified::SHADER, 2),
        VoxelPass::interface::<ParamsPush>(preintegrated::SHADER, 1),
        VoxelPass::interface::<ParamsPush>(step_table::SHADER, 1),
        table_build::interface(),
    ]
}

/// docs/MODEL.md §2's default opacity unit, in box units.
pub const DEFAULT_OPACITY_UNIT: f64 = 1.0 / 256.0;

/// What a run of entries holds: one point's value, or a segment's interpolation.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Span {
    Constant([f64; 4]),
    Linear(ControlPoint, ControlPoint),
}

/// One control point `(x, r, g, b, a)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControlPoint {
    pub x: f64,
    pub rgba: [f64; 4],
}

/// A validated transfer function.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    points: Vec<ControlPoint>,
    opacity_unit: f64,
}

/// The largest colour (emission, a light's colour, a shading coefficient) the renderers take:
/// products of three of them stay finite in f32 (1e36 < 3.4e38), so no pixel becomes infinite
/// or NaN on the GPU.
pub const MAX_COLOUR: f64 = 1e12;
/// The range of `opacity_unit`: the GPU divides steps of 1e-5 to 10 box units by it in f32,
/// and the quotient must stay a finite, normal f32.
pub const OPACITY_UNIT_RANGE: [f64; 2] = [1e-30, 1e30];

impl TransferFunction {
    /// Checks docs/MODEL.md §2's constraints (docs/MODEL.md §2): at least one point, `x` sorted in
    /// `[0,1]`, every value finite, opacity in `[0,1]`, colours in `[0, MAX_COLOUR]` (they may
    /// exceed 1: HDR emission stays unclamped in float targets and EXR), `opacity_unit` in
    /// [`OPACITY_UNIT_RANGE`].
    pub fn new(points: Vec<ControlPoint>, opacity_unit: f64) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::invalid("transfer function has no control points"));
        }
        for (index, point) in points.iter().enumerate() {
            let values = std::iter::once(point.x).chain(point.rgba);
            if values.clone().any(|v| !v.is_finite()) {
                return Err(Error::invalid(format!(
                    "transfer point {index} has a non-finite value"
                )));
            }
            let [r, g, b, a] = point.rgba;
            if !(0.0..=1.0).contains(&point.x) || !(0.0..=1.0).contains(&a) {
                return Err(Error::invalid(format!(
                    "transfer point {index}: x and a must lie in [0, 1]"
                )));
            }
            if [r, g, b].iter().any(|&c| c < 0.0) {
                return Err(Error::invalid(format!(
                    "transfer point {index} has a negative colour"
                )));
            }
            if [r, g, b].iter().any(|&c| c > MAX_COLOUR) {
                return Err(Error::invalid(format!(
                    "transfer point {index} has a colour above {MAX_COLOUR:e} (f32 products would overflow)"
                )));
            }
        }
        if let Some(index) = points.windows(2).position(|w| w[1].x < w[0].x) {
            return Err(Error::invalid(format!(
                "transfer points are not sorted by x (point {} < point {index})",
                index + 1
            )));
        }
        let [least, most] = OPACITY_UNIT_RANGE;
        if !(least..=most).contains(&opacity_unit) {
            return Err(Error::invalid(format!(
                "opacity_unit {} must lie in [{least:e}, {most:e}] box units",
                crate::error::Short(opacity_unit)
            )));
        }
        Ok(Self {
            points,
            opacity_unit,
        })
    }

    /// From `[x, r, g, b, a]` rows, as a scene file writes them.
    pub fn from_rows(rows: &[[f64; 5]], opacity_unit: f64) -> Result<Self> {
        let points = rows
            .iter()
            .map(|r| ControlPoint {
                x: r[0],
                rgba: [r[1], r[2], r[3], r[4]],
            })
            .collect();
        Self::new(points, opacity_unit)
    }

    pub fn points(&self) -> &[ControlPoint] {
        &self.points
    }

    pub fn opacity_unit(&self) -> f64 {
        self.opacity_unit
    }

    /// RGBA at scalar `s`: linear between points, clamped to the end points outside them
    /// (NaN evaluates as the first point, like the window's low end).
    pub fn evaluate(&self, s: f64) -> [f64; 4] {
        let points = &self.points;
        let first = points[0];
        let last = points[points.len() - 1];
        if s <= first.x || s.is_nan() {
            return first.rgba;
        }
        if s >= last.x {
            return last.rgba;
        }
        let upper = points.partition_point(|p| p.x <= s).min(points.len() - 1);
        let (p0, p1) = (points[upper - 1], points[upper]);
        let width = p1.x - p0.x;
        if width <= 0.0 {
            return p1.rgba;
        }
        let w = (s - p0.x) / width;
        std::array::from_fn(|c| p0.rgba[c] + (p1.rgba[c] - p0.rgba[c]) * w)
    }

    /// RGBA at `s` as a lookup table of `entries` entries gives it on the GPU
    /// (`texture::table_entries`): colour and optical depth `-ln(1 - a)` interpolated linearly
    /// between entries at `i / (entries - 1)`, the weight rounded as `precision` says. Not the
    /// model: what the table makes of it (`testing`'s error budget).
    pub fn evaluate_table(
        &self,
        s: f64,
        entries: u32,
        precision: Option<crate::volume::WeightPrecision>,
    ) -> [f64; 4] {
        let last = f64::from(entries.max(2) - 1);
        let x = if s.is_nan() {
            0.0
        } else {
            s.clamp(0.0, 1.0) * last
        };
        let i = x.floor().min(last - 1.0);
        let w = precision.map_or(x - i, |p| p.round(x - i));
        let entry = |x: f64| {
            let [r, g, b, a] = self.evaluate(x / last);
            [r, g, b, optical_depth_per_unit(a).min(1e30)]
        };
        let (lo, hi) = (entry(i), entry(i + 1.0));
        // The weighted sum, not `lo + (hi - lo) * w`: with a 1e30 (opaque) entry the
        // difference form cancels to 0 at w = 1 instead of giving `hi`.
        let [r, g, b, depth] = std::array::from_fn(|c| lo[c] * (1.0 - w) + hi[c] * w);
        [r, g, b, opacity_of_depth(depth)]
    }

    /// Extinction `kappa(s) = -ln(1 - a(s)) / opacity_unit` (infinite where `a = 1`).
    pub fn extinction(&self, s: f64) -> f64 {
        optical_depth_per_unit(self.evaluate(s)[3]) / self.opacity_unit
    }

    /// Maximum opacity over `[s0, s1]` (for empty-space decisions): the PL maximum is at an
    /// end or a control point.
    pub fn max_opacity(&self, s0: f64, s1: f64) -> f64 {
        let (lo, hi) = (s0.min(s1), s0.max(s1));
        self.points
            .iter()
            .filter(|p| p.x > lo && p.x < hi)
            .map(|p| p.rgba[3])
            .chain([self.evaluate(lo)[3], self.evaluate(hi)[3]])
            .fold(0.0, f64::max)
    }

    /// Calls `span(entries, what)` for the runs of entries of a table of `size`, in order, that
    /// hold the first point, each segment, the last point (some runs empty), as
    /// [`Self::evaluate`] gives them at `s = i / (size - 1)`: the first point up to its `x`,
    /// then each segment from its start (included) to its end (excluded; a segment of no width
    /// holds no entry), then the last point from its `x` on. Both table builders cut the
    /// function here (`texture`, `table_build`).
    pub(crate) fn for_each_span(&self, size: u32, mut span: impl FnMut(Range<usize>, Span)) {
        let points = self.points();
        let (first, last) = (points[0], points[points.len() - 1]);
        let step = 1.0 / f64::from(size - 1);
        let size = size as usize;
        let at = |i: usize| f64::from(i as u32) * step;
        let mut i = 0;
        while i < size && at(i) <= first.x {
            i += 1;
        }
        span(0..i, Span::Constant(first.rgba));
        for pair in points.windows(2) {
            let start = i;
            while i < size && at(i) < pair[1].x && at(i) < last.x {
                i += 1;
            }
            span(start..i, Span::Linear(pair[0], pair[1]));
        }
        span(i..size, Span::Constant(last.rgba));
    }
}

/// `-ln(1 - a)`, the optical depth of one opacity unit, computed without cancellation for tiny `a`.
pub fn optical_depth_per_unit(alpha: f64) -> f64 {
    -(-alpha).ln_1p()
}

/// `1 - exp(-tau)`, the opacity of optical depth `tau`, without cancellation for tiny `tau`.
pub fn opacity_of_depth(tau: f64) -> f64 {
    -(-tau).exp_m1()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/ACCURACY.md, "The opacity correction in f32": the form the shaders use (optical
    /// depth per unit from `ln_1p` in f64, then `1 - exp(-tau)` with a series below 1e-3, in
    /// f32) against the naive `1 - pow(1 - a, d / u)` in f32, both against f64. The used form
    /// keeps 1e-6 relative precision down to `a = 1e-7` and gives exactly 1 for `a = 1`; the
    /// naive one loses it in `1 - a` and in the final subtraction.
    #[test]
    fn the_opacity_correction_keeps_relative_precision_in_f32() {
        let used = |a: f64, ratio: f64| -> f32 {
            let depth = if a >= 1.0 {
                1.0e30f32
            } else {
                optical_depth_per_unit(a) as f32
            };
            // shaders/common/optics.glsl's `opacity_of_depth`.
            let tau = depth * ratio as f32;
            if tau < 0.05 {
                tau * (1.0 - tau * (0.5 - tau * (1.0 / 6.0 - tau / 24.0)))
            } else {
                1.0 - (-tau).exp()
            }
        };
        let naive = |a: f64, ratio: f64| -> f32 { 1.0 - (1.0 - a as f32).powf(ratio as f32) };
        let mut worst_used = 0.0f64;
        let mut worst_naive = 0.0f64;
        for a in [1e-7, 1e-6, 1e-4, 1e-2, 0.5, 0.99, 1.0 - 1e-6] {
            for ratio in [1e-3, 0.1, 1.0, 10.0, 1000.0] {
                let exact = opacity_of_depth(optical_depth_per_unit(a) * ratio);
                let relative = |x: f32| (f64::from(x) - exact).abs() / exact;
                worst_used = worst_used.max(relative(used(a, ratio)));
                worst_naive = worst_naive.max(relative(naive(a, ratio)));
                assert!(
                    relative(used(a, ratio)) < 1e-6,
                    "a {a}, d/u {ratio}: used {} vs {exact}",
                    used(a, ratio)
                );
            }
        }
        println!("worst relative error: used {worst_used:.2e}, naive {worst_naive:.2e}");
        assert!(
            worst_naive > 1e-2,
            "the naive form is this bad: {worst_naive}"
        );
        assert_eq!(used(1.0, 1e-3), 1.0, "a = 1 is opaque at any step");
        assert!(used(1.0 - 1e-6, 1e-3) < 1.0, "below 1 stays below 1");
    }

    fn tf(rows: &[[f64; 5]]) -> TransferFunction {
        TransferFunction::from_rows(rows, 1.0 / 256.0).expect("tf")
    }

    fn close(a: [f64; 4], b: [f64; 4]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12)
    }

    #[test]
    fn evaluate_by_hand() {
        let f = tf(&[
            [0.2, 0.1, 0.2, 0.3, 0.4],
            [0.6, 0.5, 0.6, 0.7, 0.8],
            [0.6, 1.0, 1.0, 1.0, 1.0],
            [0.9, 0.0, 0.0, 0.0, 0.0],
        ]);
        // Clamped to the end points outside them.
        assert!(close(f.evaluate(0.0), [0.1, 0.2, 0.3, 0.4]));
        assert!(close(f.evaluate(-3.0), [0.1, 0.2, 0.3, 0.4]));
        assert!(close(f.evaluate(1.0), [0.0; 4]));
        // At the points and half-way between them.
        assert!(close(f.evaluate(0.2), [0.1, 0.2, 0.3, 0.4]));
        assert!(close(f.evaluate(0.4), [0.3, 0.4, 0.5, 0.6]));
        assert!(close(f.evaluate(0.3), [0.2, 0.3, 0.4, 0.5]));
        // A repeated x is a step: the later point's values from there on.
        assert!(close(f.evaluate(0.6), [1.0; 4]));
        assert!(close(f.evaluate(0.75), [0.5; 4]));
        // NaN evaluates as the first point, like the window's low end.
        assert!(close(f.evaluate(f64::NAN), [0.1, 0.2, 0.3, 0.4]));
    }

    #[test]
    fn one_point_is_constant_and_extinction_follows_opacity() {
        let f = tf(&[[0.5, 0.25, 0.5, 0.75, 0.5]]);
        for s in [0.0, 0.5, 1.0] {
            assert!(close(f.evaluate(s), [0.25, 0.5, 0.75, 0.5]));
        }
        // kappa = -ln(1 - a) / unit: a = 0.5 per 1/256 is ln 2 * 256.
        assert!((f.extinction(0.3) - std::f64::consts::LN_2 * 256.0).abs() < 1e-9);
        let opaque = tf(&[[0.0, 1.0, 1.0, 1.0, 1.0]]);
        assert_eq!(opaque.extinction(0.5), f64::INFINITY);
    }

    #[test]
    fn max_opacity_sees_peaks_between_the_ends() {
        let f = tf(&[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.5, 1.0, 1.0, 1.0, 0.9],
            [1.0, 0.0, 0.0, 0.0, 0.1],
        ]);
        assert!((f.max_opacity(0.25, 0.75) - 0.9).abs() < 1e-12);
        assert!((f.max_opacity(0.75, 0.25) - 0.9).abs() < 1e-12);
        assert!((f.max_opacity(0.0, 0.25) - 0.45).abs() < 1e-12);
        assert!((f.max_opacity(0.9, 1.0) - 0.26).abs() < 1e-12);
    }
}

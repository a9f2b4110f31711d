//! Summaries of repeated measurements (min, median, max) and image errors against a reference,
//! a sweep's rows of them and their Pareto front: what the sweep measures and the plots draw.

use serde::Serialize;

use dvr::output::FloatImage;
use dvr::testing::{compare, CompareBounds, FailBudget};

/// Minimum, median and maximum of a series of measurements.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    pub min: f64,
    pub median: f64,
    pub max: f64,
}

impl Summary {
    /// The summary of `values` (NaNs ignored); all zero when there is nothing to summarise.
    pub fn of(values: &[f64]) -> Self {
        let mut sorted: Vec<f64> = values.iter().copied().filter(|v| !v.is_nan()).collect();
        sorted.sort_by(f64::total_cmp);
        match (sorted.first(), sorted.last()) {
            (Some(&min), Some(&max)) => Self {
                min,
                median: median_of_sorted(&sorted),
                max,
            },
            _ => Self::default(),
        }
    }
}

/// The median of sorted values: the middle one, or the mean of the two middle ones.
fn median_of_sorted(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// The median of integer counts (the lower middle one for an even count, so it is a count
/// that was observed).
pub fn median_count(values: &[u64]) -> Option<u64> {
    let mut sorted = values.to_vec();
    sorted.sort_unstable();
    sorted.get(sorted.len().saturating_sub(1) / 2).copied()
}

/// The error of an image against a reference over the RGB channels, in linear values (the
/// float images before 8-bit encoding).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct ImageError {
    /// Root of the mean squared difference over all pixels and the three channels.
    pub rmse: f64,
    /// Largest absolute difference of one channel.
    pub max_abs: f64,
    /// Peak signal-to-noise ratio in dB for a peak of 1: `20 log10(1 / rmse)`; infinite for
    /// identical images.
    pub psnr_db: f64,
}

impl ImageError {
    /// Compares `image` with `reference` (same size), RGB only. A NaN counts as an infinite
    /// difference.
    pub fn between(image: &FloatImage, reference: &FloatImage) -> dvr::Result<Self> {
        let everything = CompareBounds {
            threshold: [f64::INFINITY; 4],
            failing: FailBudget::Count(0),
            rmse: None,
            alpha: false,
        };
        let c = compare(image, reference, &everything)?;
        Ok(Self {
            rmse: c.rmse,
            max_abs: c.max_abs,
            psnr_db: psnr(c.rmse),
        })
    }
}

/// PSNR in dB of an RMSE for a peak value of 1.
pub fn psnr(rmse: f64) -> f64 {
    if rmse > 0.0 {
        -20.0 * rmse.log10()
    } else {
        f64::INFINITY
    }
}

/// A float for JSON: non-finite values become `null` (JSON has no infinity or NaN).
pub(crate) fn finite(value: f64) -> Option<f64> {
    value.is_finite().then_some(value)
}

/// One combination's measurements.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepRow {
    pub index: usize,
    /// The combination, in axis order.
    pub params: Vec<(String, String)>,
    /// What the plots group by: the `method` value of the combination (a preset name or a
    /// method), else the scene's method.
    pub label: String,
    pub method: String,
    pub framebuffer: String,
    /// The sampling distance, when the scene samples by step.
    pub step: Option<f64>,
    /// Slices per frame (slicing).
    pub slices: Option<u32>,
    /// Volume samples per frame.
    pub samples: Option<u64>,
    pub fragments: Option<u64>,
    pub gpu_ms: Summary,
    pub wall_ms_median: f64,
    pub error: ImageError,
    /// Why this combination could not be measured (the other fields are then empty).
    pub failure: Option<String>,
}

/// The points on the Pareto front of (time, error) pairs: those no other point beats in both
/// (lower or equal in both, lower in one). Returns indices sorted by time.
pub fn pareto_front(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].0.is_finite() && points[i].1.is_finite())
        .collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let mut front = Vec::new();
    let mut best = f64::INFINITY;
    for i in order {
        if points[i].1 < best {
            best = points[i].1;
            front.push(i);
        }
    }
    front
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summaries() {
        assert_eq!(
            Summary::of(&[3.0, 1.0, 2.0]),
            Summary {
                min: 1.0,
                median: 2.0,
                max: 3.0
            }
        );
        assert_eq!(Summary::of(&[4.0, 1.0, 2.0, 3.0]).median, 2.5);
        assert_eq!(Summary::of(&[]), Summary::default());
        assert_eq!(median_count(&[5, 1, 3, 2]), Some(2));
        assert_eq!(median_count(&[]), None);
    }

    #[test]
    fn image_error_by_hand() -> dvr::Result<()> {
        let a = FloatImage::filled(2, 1, [0.5, 0.5, 0.5, 1.0]);
        let mut b = a.clone();
        b.pixels[1] = [0.5, 0.5, 0.9, 0.0];
        let e = ImageError::between(&a, &b)?;
        // One channel of six off by 0.4: rmse = sqrt(0.16 / 6).
        assert!((e.rmse - (0.16f64 / 6.0).sqrt()).abs() < 1e-7);
        assert!((e.max_abs - 0.4).abs() < 1e-6);
        assert!((e.psnr_db - psnr(e.rmse)).abs() < 1e-12);
        assert_eq!(ImageError::between(&a, &a)?.psnr_db, f64::INFINITY);
        Ok(())
    }

    #[test]
    fn pareto() {
        let points = [(1.0, 5.0), (2.0, 3.0), (3.0, 4.0), (4.0, 1.0), (2.0, 6.0)];
        assert_eq!(pareto_front(&points), vec![0, 1, 3]);
        assert!(pareto_front(&[]).is_empty());
    }
}

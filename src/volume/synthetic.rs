//! Synthetic test volumes of SPEC §1: float data in `[0, 1]` with the window fixed to `[0, 1]`,
//! each voxel holding the analytic signal at its centre in box space. They need no files, so
//! tests and demos can compare renderers on signals whose shape is known exactly.

use std::f64::consts::PI;
use std::fmt;
use std::str::FromStr;

use glam::DVec3;
use rayon::prelude::*;

use super::{Volume, VoxelData};
use crate::error::{Error, Result};

/// The largest voxel count [`generate`] accepts (4 GiB of f32): beyond it the allocation alone
/// would likely abort the process instead of failing cleanly.
pub const MAX_VOXELS: u64 = 1 << 30;

/// Marschner-Lobb frequency `fM` (SPEC §1).
const ML_FREQUENCY: f64 = 6.0;
/// Marschner-Lobb `alpha` (SPEC §1).
const ML_ALPHA: f64 = 0.25;

/// Which analytic signal to sample.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Synthetic {
    /// 1 everywhere.
    Uniform,
    /// `max(0, 1 - |p| / 0.5)`: a cone-shaped ball of radius 0.5 peaking at the centre.
    Sphere,
    /// The Marschner-Lobb signal (`fM = 6`, `alpha = 0.25`) on `[-1,1]^3 = 2p`.
    MarschnerLobb,
}

impl Synthetic {
    /// Every kind, in the order messages list them.
    pub const ALL: [Synthetic; 3] = [Self::Uniform, Self::Sphere, Self::MarschnerLobb];

    /// The name a scene file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::Sphere => "sphere",
            Self::MarschnerLobb => "marschner-lobb",
        }
    }

    /// The signal at box-space point `p`, in `[0, 1]`.
    pub fn value_at(self, p: DVec3) -> f64 {
        let value = match self {
            Self::Uniform => 1.0,
            Self::Sphere => (1.0 - p.length() / 0.5).max(0.0),
            Self::MarschnerLobb => marschner_lobb(2.0 * p),
        };
        // Rounding can push the analytic forms a hair outside [0, 1].
        value.clamp(0.0, 1.0)
    }
}

impl fmt::Display for Synthetic {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Synthetic {
    type Err = Error;

    fn from_str(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|kind| kind.name() == name)
            .ok_or_else(|| {
                let valid: Vec<&str> = Self::ALL.iter().map(|k| k.name()).collect();
                Error::invalid(format!(
                    "unknown synthetic volume `{name}` (expected one of: {})",
                    valid.join(", ")
                ))
            })
    }
}

/// The Marschner-Lobb signal at `(x, y, z)` in `[-1, 1]^3`.
fn marschner_lobb(q: DVec3) -> f64 {
    let r = (q.x * q.x + q.y * q.y).sqrt();
    let rho = (2.0 * PI * ML_FREQUENCY * (PI * r / 2.0).cos()).cos();
    (1.0 - (PI * q.z / 2.0).sin() + ML_ALPHA * (1.0 + rho)) / (2.0 * (1.0 + ML_ALPHA))
}

/// Samples `kind` at the voxel centres of a `size` grid with spacing 1: voxel `(i, j, k)` sits
/// at `p = (2t - 1) h`, `t = ((i + 0.5)/nx, (j + 0.5)/ny, (k + 0.5)/nz)`, `h = dims / (2 max dims)`.
pub fn generate(kind: Synthetic, size: [u32; 3]) -> Result<Volume> {
    if size.contains(&0) {
        return Err(Error::invalid(format!(
            "synthetic volume size {size:?} contains a zero"
        )));
    }
    // u128: three u32 factors cannot overflow it.
    let count: u128 = size.iter().map(|&n| u128::from(n)).product();
    if count > u128::from(MAX_VOXELS) {
        return Err(Error::invalid(format!(
            "synthetic volume size {size:?} has {count} voxels, more than the {MAX_VOXELS} allowed"
        )));
    }
    let [nx, ny, nz] = size.map(f64::from);
    let half = DVec3::new(nx, ny, nz) / (2.0 * nx.max(ny).max(nz));
    let slice_len = size[0] as usize * size[1] as usize;
    let mut data = vec![0.0f32; slice_len * size[2] as usize];
    // One z slice per task: large enough to amortise scheduling, small enough to balance.
    data.par_chunks_mut(slice_len)
        .enumerate()
        .for_each(|(k, slice)| {
            let tz = (k as f64 + 0.5) / nz;
            for (index, voxel) in slice.iter_mut().enumerate() {
                let i = index % size[0] as usize;
                let j = index / size[0] as usize;
                let t = DVec3::new((i as f64 + 0.5) / nx, (j as f64 + 0.5) / ny, tz);
                let p = (t * 2.0 - 1.0) * half;
                *voxel = kind.value_at(p) as f32;
            }
        });
    Volume::new(size, [1.0; 3], VoxelData::F32(data))?.with_window([0.0, 1.0])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn voxel(volume: &Volume, i: u32, j: u32, k: u32) -> f64 {
        volume.scalar(i, j, k)
    }

    #[test]
    fn names_round_trip() {
        for kind in Synthetic::ALL {
            assert_eq!(kind.name().parse::<Synthetic>().ok(), Some(kind));
            assert_eq!(kind.to_string(), kind.name());
        }
    }

    #[test]
    fn unknown_name_lists_valid_ones() {
        let message = match "torus".parse::<Synthetic>() {
            Err(Error::Invalid(message)) => message,
            other => panic!("expected Error::Invalid, got {other:?}"),
        };
        assert!(message.contains("torus"), "{message}");
        for kind in Synthetic::ALL {
            assert!(message.contains(kind.name()), "{message}");
        }
    }

    #[test]
    fn uniform_is_one_with_fixed_window() -> Result<()> {
        let volume = generate(Synthetic::Uniform, [3, 4, 5])?;
        assert_eq!(volume.dims(), [3, 4, 5]);
        assert_eq!(volume.window(), [0.0, 1.0]);
        assert_eq!(volume.spacing(), [1.0; 3]);
        assert!(matches!(volume.data(), VoxelData::F32(_)));
        assert_eq!(voxel(&volume, 2, 3, 4), 1.0);
        assert_eq!(voxel(&volume, 0, 0, 0), 1.0);
        Ok(())
    }

    #[test]
    fn sphere_voxel_values() -> Result<()> {
        // Even size: the centre voxels sit half a voxel off the origin on each axis.
        let volume = generate(Synthetic::Sphere, [4, 4, 4])?;
        // Voxel (2,2,2): t = 0.625, p = 0.125 on each axis (h = 0.5).
        let p = (3.0f64 * 0.125 * 0.125).sqrt();
        let expected = 1.0 - p / 0.5;
        assert!((voxel(&volume, 2, 2, 2) - expected).abs() < 1e-6);
        // The corner voxel (p = 0.375 per axis, |p| ~ 0.65) is outside the ball.
        assert_eq!(voxel(&volume, 0, 0, 0), 0.0);
        // Odd size: the centre voxel is at the origin.
        let odd = generate(Synthetic::Sphere, [5, 5, 5])?;
        assert!((voxel(&odd, 2, 2, 2) - 1.0).abs() < 1e-7);
        // Voxel (3,2,2): p = (0.2, 0, 0).
        assert!((voxel(&odd, 3, 2, 2) - 0.6).abs() < 1e-6);
        Ok(())
    }

    #[test]
    fn sphere_respects_non_cubic_box() -> Result<()> {
        // dims (8, 4, 2): h = (0.5, 0.25, 0.125). Voxel (7, 1, 0): t = (15/16, 3/8, 1/4).
        let volume = generate(Synthetic::Sphere, [8, 4, 2])?;
        let p = DVec3::new(
            (2.0 * 15.0 / 16.0 - 1.0) * 0.5,
            (2.0 * 3.0 / 8.0 - 1.0) * 0.25,
            (2.0 * 0.25 - 1.0) * 0.125,
        );
        let expected = (1.0 - p.length() / 0.5).max(0.0);
        assert!((voxel(&volume, 7, 1, 0) - expected).abs() < 1e-6);
        Ok(())
    }

    #[test]
    fn marschner_lobb_voxel_values() -> Result<()> {
        // Odd size so that the centre voxel is at the origin: r = 0, z = 0, so the signal is
        // (1 + alpha (1 + cos(2 pi fM))) / (2 (1 + alpha)) = (1 + 2 alpha) / (2 + 2 alpha).
        let volume = generate(Synthetic::MarschnerLobb, [9, 9, 9])?;
        let centre = (1.0 + 2.0 * ML_ALPHA) / (2.0 * (1.0 + ML_ALPHA));
        assert!((voxel(&volume, 4, 4, 4) - centre).abs() < 1e-6);
        // Voxel (4, 4, 8): p = (0, 0, 4/9), so z = 8/9, r = 0.
        let z = 8.0 / 9.0;
        let expected = (1.0 - (PI * z / 2.0).sin() + 2.0 * ML_ALPHA) / (2.0 * (1.0 + ML_ALPHA));
        assert!((voxel(&volume, 4, 4, 8) - expected).abs() < 1e-6);
        // Voxel (8, 4, 4): p = (4/9, 0, 0), so r = 8/9, z = 0.
        let r = 8.0 / 9.0;
        let rho = (2.0 * PI * ML_FREQUENCY * (PI * r / 2.0).cos()).cos();
        let expected = (1.0 + ML_ALPHA * (1.0 + rho)) / (2.0 * (1.0 + ML_ALPHA));
        assert!((voxel(&volume, 8, 4, 4) - expected).abs() < 1e-6);
        Ok(())
    }

    #[test]
    fn values_stay_in_unit_range() -> Result<()> {
        for kind in Synthetic::ALL {
            let volume = generate(kind, [17, 12, 9])?;
            let VoxelData::F32(values) = volume.data() else {
                panic!("synthetic data must be f32");
            };
            assert!(values.iter().all(|v| (0.0..=1.0).contains(v)), "{kind}");
        }
        Ok(())
    }

    #[test]
    fn rejects_bad_sizes() {
        assert!(matches!(
            generate(Synthetic::Sphere, [0, 4, 4]),
            Err(Error::Invalid(_))
        ));
        assert!(matches!(
            generate(Synthetic::Sphere, [u32::MAX, u32::MAX, 2]),
            Err(Error::Invalid(_))
        ));
    }
}

//! Synthetic test volumes of docs/MODEL.md §1: float data in `[0, 1]` with the window fixed to `[0, 1]`,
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

/// Marschner-Lobb frequency `fM` (docs/MODEL.md §1).
const ML_FREQUENCY: f64 = 6.0;
/// Marschner-Lobb `alpha` (docs/MODEL.md §1).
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
    /// A stand-in for the course's aneurysm data set: thin tubes in empty space. Eight
    /// straight vessel segments `a -> b` of radius `r` ([`ANEURYSM_VESSELS`]) and a sac, the
    /// ball of radius 0.06 at `(0.06, 0.02, 0.04)`; with `d` the distance to a segment's axis
    /// (or the sac's centre), each contributes `clamp(2 (1 - d / r), 0, 1)` (1 on the inner half
    /// of the radius, falling linearly to 0 at the wall) and the value is the largest
    /// contribution. Everything else is 0.
    Aneurysm,
    /// A stand-in for the course's foot: bone-like shells in soft tissue. Seven ellipsoids
    /// ([`FOOT_BONES`], centre `c`, semi-axes `a`, turned by `yaw` about +y); with
    /// `e = |R(-yaw)(p - c) / a|` a bone is 1 on the shell `|e - 0.9| <= 0.05`, falling
    /// linearly to 0 at `|e - 0.9| = 0.1`, and holds marrow of 0.35 inside (`e < 0.8`). The soft
    /// tissue is the ellipsoid `c = (0, -0.05, 0)`, `a = (0.46, 0.2, 0.3)` with value 0.15 (where
    /// `e <= 1`). The value is the largest of all of them.
    Foot,
    /// A stand-in for the course's engine block: a dense machined part. Signed distances `sd`
    /// (box units) combine as solid geometry: a block `|x| <= 0.42, |y| <= 0.22, |z| <= 0.3`
    /// with eight fins on top (`0.22 <= y <= 0.34`, `|z| <= 0.28`, 0.02 thick at
    /// `x = -0.35 + 0.1 k`), minus three bores along z (radius 0.085 at `x = -0.25, 0, 0.25`,
    /// `y = 0`) and a transverse channel along x (radius 0.05 at `y = -0.12`, `z = 0`); metal
    /// has the value 0.7. Four bolts (cylinders along y of radius 0.03 at `x = +-0.36`,
    /// `z = +-0.24`, `|y| <= 0.26`) have the value 1. Each solid's value is scaled by the
    /// edge coverage `clamp(0.5 - sd / w, 0, 1)` with `w = 1/128`, and the largest is taken.
    Engine,
}

/// The aneurysm's vessels: `(a, b, r)`, segment ends and radius in box space.
pub const ANEURYSM_VESSELS: [([f64; 3], [f64; 3], f64); 8] = [
    ([0.0, -0.48, 0.0], [0.0, -0.05, 0.0], 0.03),
    ([0.0, -0.05, 0.0], [-0.3, 0.3, 0.1], 0.022),
    ([0.0, -0.05, 0.0], [0.28, 0.25, -0.12], 0.022),
    ([-0.15, 0.125, 0.05], [-0.38, 0.05, -0.28], 0.012),
    ([0.14, 0.1, -0.06], [0.38, -0.1, 0.22], 0.012),
    ([-0.3, 0.3, 0.1], [-0.2, 0.46, 0.32], 0.015),
    ([0.28, 0.25, -0.12], [0.42, 0.44, -0.05], 0.015),
    ([0.0, -0.3, 0.0], [-0.3, -0.4, 0.3], 0.012),
];

/// The foot's bones: `(c, a, yaw)`, centre, semi-axes and turn about +y in degrees.
pub const FOOT_BONES: [([f64; 3], [f64; 3], f64); 7] = [
    // Heel (calcaneus) and ankle (talus).
    ([-0.3, -0.08, 0.0], [0.13, 0.09, 0.08], 0.0),
    ([-0.17, 0.04, 0.0], [0.09, 0.07, 0.07], 0.0),
    // Five metatarsals fanning out towards the toes.
    ([0.12, -0.05, -0.16], [0.2, 0.032, 0.032], 18.0),
    ([0.14, -0.04, -0.08], [0.21, 0.032, 0.032], 9.0),
    ([0.15, -0.04, 0.0], [0.22, 0.034, 0.034], 0.0),
    ([0.14, -0.04, 0.08], [0.21, 0.032, 0.032], -9.0),
    ([0.12, -0.05, 0.16], [0.2, 0.032, 0.032], -18.0),
];

impl Synthetic {
    /// Every kind, in the order messages list them.
    pub const ALL: [Synthetic; 6] = [
        Self::Uniform,
        Self::Sphere,
        Self::MarschnerLobb,
        Self::Aneurysm,
        Self::Foot,
        Self::Engine,
    ];

    /// The name a scene file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Uniform => "uniform",
            Self::Sphere => "sphere",
            Self::MarschnerLobb => "marschner-lobb",
            Self::Aneurysm => "aneurysm",
            Self::Foot => "foot",
            Self::Engine => "engine",
        }
    }

    /// The signal at box-space point `p`, in `[0, 1]`.
    pub fn value_at(self, p: DVec3) -> f64 {
        let value = match self {
            Self::Uniform => 1.0,
            Self::Sphere => (1.0 - p.length() / 0.5).max(0.0),
            Self::MarschnerLobb => marschner_lobb(2.0 * p),
            Self::Aneurysm => aneurysm(p),
            Self::Foot => foot(p),
            Self::Engine => engine(p),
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

/// Distance from `p` to the segment `a -> b`.
fn segment_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-30)).clamp(0.0, 1.0);
    (p - (a + t * ab)).length()
}

/// A tube's profile: 1 on the inner half of the radius, linear to 0 at the wall.
fn tube(d: f64, r: f64) -> f64 {
    (2.0 * (1.0 - d / r)).clamp(0.0, 1.0)
}

fn aneurysm(p: DVec3) -> f64 {
    let sac = tube((p - DVec3::new(0.06, 0.02, 0.04)).length(), 0.06);
    ANEURYSM_VESSELS.iter().fold(sac, |value, &(a, b, r)| {
        value.max(tube(segment_distance(p, DVec3::from(a), DVec3::from(b)), r))
    })
}

/// The normalised radius `|q / a|` of `p` in an ellipsoid centred at `c`, turned by `yaw`
/// degrees about +y.
fn ellipsoid_radius(p: DVec3, c: DVec3, a: DVec3, yaw: f64) -> f64 {
    let (sin, cos) = (-yaw.to_radians()).sin_cos();
    let q = p - c;
    let q = DVec3::new(cos * q.x + sin * q.z, q.y, -sin * q.x + cos * q.z);
    (q / a).length()
}

fn foot(p: DVec3) -> f64 {
    let tissue = ellipsoid_radius(
        p,
        DVec3::new(0.0, -0.05, 0.0),
        DVec3::new(0.46, 0.2, 0.3),
        0.0,
    );
    let soft = if tissue <= 1.0 { 0.15 } else { 0.0 };
    FOOT_BONES.iter().fold(soft, |value, &(c, a, yaw)| {
        let e = ellipsoid_radius(p, DVec3::from(c), DVec3::from(a), yaw);
        let shell = (2.0 - 20.0 * (e - 0.9).abs()).clamp(0.0, 1.0);
        let marrow = if e < 0.8 { 0.35 } else { 0.0 };
        value.max(shell).max(marrow)
    })
}

/// Signed distance to the axis-aligned box `|q - c| <= h`.
fn box_distance(p: DVec3, c: DVec3, h: DVec3) -> f64 {
    let q = (p - c).abs() - h;
    q.max(DVec3::ZERO).length() + q.max_element().min(0.0)
}

/// Signed distance to a capped cylinder of radius `r` about the axis through `c` along
/// coordinate `axis` (0, 1, 2), of half-length `half`.
fn cylinder_distance(p: DVec3, c: DVec3, axis: usize, r: f64, half: f64) -> f64 {
    let q = p - c;
    let (along, across) = match axis {
        0 => (q.x, (q.y * q.y + q.z * q.z).sqrt()),
        1 => (q.y, (q.x * q.x + q.z * q.z).sqrt()),
        _ => (q.z, (q.x * q.x + q.y * q.y).sqrt()),
    };
    let d = glam::DVec2::new(across - r, along.abs() - half);
    d.max(glam::DVec2::ZERO).length() + d.max_element().min(0.0)
}

fn engine(p: DVec3) -> f64 {
    let coverage = |sd: f64| (0.5 - sd * 128.0).clamp(0.0, 1.0);
    let mut metal = box_distance(p, DVec3::ZERO, DVec3::new(0.42, 0.22, 0.3));
    for k in 0..8 {
        let x = -0.35 + 0.1 * f64::from(k);
        let fin = box_distance(p, DVec3::new(x, 0.28, 0.0), DVec3::new(0.01, 0.06, 0.28));
        metal = metal.min(fin);
    }
    for x in [-0.25, 0.0, 0.25] {
        let bore = cylinder_distance(p, DVec3::new(x, 0.0, 0.0), 2, 0.085, 1.0);
        metal = metal.max(-bore);
    }
    let channel = cylinder_distance(p, DVec3::new(0.0, -0.12, 0.0), 0, 0.05, 1.0);
    metal = metal.max(-channel);
    let bolts = [(-0.36, -0.24), (-0.36, 0.24), (0.36, -0.24), (0.36, 0.24)]
        .iter()
        .map(|&(x, z)| cylinder_distance(p, DVec3::new(x, 0.0, z), 1, 0.03, 0.26))
        .fold(f64::INFINITY, f64::min);
    (0.7 * coverage(metal)).max(coverage(bolts))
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
    fn stand_ins_have_their_shapes() -> Result<()> {
        // Aneurysm: on the trunk's axis 1, in the empty corner 0, in the sac 1.
        assert_eq!(
            Synthetic::Aneurysm.value_at(DVec3::new(0.0, -0.3, 0.0)),
            1.0
        );
        assert_eq!(
            Synthetic::Aneurysm.value_at(DVec3::new(0.45, -0.45, 0.45)),
            0.0
        );
        assert_eq!(
            Synthetic::Aneurysm.value_at(DVec3::new(0.06, 0.02, 0.04)),
            1.0
        );
        // Half-way between the trunk's inner half and its wall: r = 0.03, d = 0.0225.
        let value = Synthetic::Aneurysm.value_at(DVec3::new(0.0225, -0.3, 0.0));
        assert!((value - 0.5).abs() < 1e-9, "{value}");
        // Foot: the heel's shell at e = 0.9 along x, marrow at its centre, tissue beside it.
        let heel = DVec3::new(-0.3, -0.08, 0.0);
        assert_eq!(
            Synthetic::Foot.value_at(heel + DVec3::new(0.9 * 0.13, 0.0, 0.0)),
            1.0
        );
        assert!((Synthetic::Foot.value_at(heel) - 0.35).abs() < 1e-12);
        assert!((Synthetic::Foot.value_at(DVec3::new(0.0, -0.1, 0.2)) - 0.15).abs() < 1e-12);
        assert_eq!(Synthetic::Foot.value_at(DVec3::new(0.45, 0.4, 0.45)), 0.0);
        // Engine: metal, a bore's axis, a bolt, outside.
        assert!((Synthetic::Engine.value_at(DVec3::new(0.125, 0.15, 0.0)) - 0.7).abs() < 1e-12);
        assert_eq!(Synthetic::Engine.value_at(DVec3::new(0.25, 0.0, 0.1)), 0.0);
        assert_eq!(Synthetic::Engine.value_at(DVec3::new(0.36, 0.1, 0.24)), 1.0);
        assert_eq!(Synthetic::Engine.value_at(DVec3::new(0.0, 0.45, 0.45)), 0.0);
        // Deterministic.
        let a = generate(Synthetic::Engine, [16, 16, 16])?;
        let b = generate(Synthetic::Engine, [16, 16, 16])?;
        assert_eq!(a.data().as_bytes(), b.data().as_bytes());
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

//! Volume data on the CPU: voxels at their stored precision, spacing, and the window that maps
//! raw values to the normalised scalar `s` of docs/MODEL.md §1. The GPU side lives in [`texture`].

pub mod bricks;
mod capacity;
pub mod encoding;
pub mod gradient;
pub mod nifti;
pub mod nrrd;
pub mod pool;
pub mod raw;
pub mod samples;
pub mod stacks;
pub mod synthetic;
pub mod texture;

use glam::DVec3;

use crate::error::{Error, Result};

/// Voxels in memory order (x fastest, then y, then z), at the precision they were stored with.
#[derive(Clone, Debug, PartialEq)]
pub enum VoxelData {
    U8(Vec<u8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    F32(Vec<f32>),
}

impl VoxelData {
    /// Number of voxels.
    pub fn len(&self) -> usize {
        match self {
            Self::U8(v) => v.len(),
            Self::U16(v) => v.len(),
            Self::I16(v) => v.len(),
            Self::F32(v) => v.len(),
        }
    }

    /// Whether there are no voxels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Bytes per voxel.
    pub fn bytes_per_voxel(&self) -> usize {
        match self {
            Self::U8(_) => 1,
            Self::U16(_) | Self::I16(_) => 2,
            Self::F32(_) => 4,
        }
    }

    /// The short type name used in sidecars and messages (`u8`, `u16`, `i16`, `f32`).
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::U8(_) => "u8",
            Self::U16(_) => "u16",
            Self::I16(_) => "i16",
            Self::F32(_) => "f32",
        }
    }

    /// The raw value of voxel `index` as f64 (NaN past the end).
    #[inline]
    pub fn value(&self, index: usize) -> f64 {
        let value = match self {
            Self::U8(v) => v.get(index).copied().map(f64::from),
            Self::U16(v) => v.get(index).copied().map(f64::from),
            Self::I16(v) => v.get(index).copied().map(f64::from),
            Self::F32(v) => v.get(index).copied().map(f64::from),
        };
        value.unwrap_or(f64::NAN)
    }

    /// The voxels as little-endian bytes, as the GPU upload consumes them.
    pub fn as_bytes(&self) -> &[u8] {
        fn bytes<T>(v: &[T]) -> &[u8] {
            // SAFETY: u8/u16/i16/f32 have no padding and every bit pattern is a valid u8.
            unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v)) }
        }
        match self {
            Self::U8(v) => v,
            Self::U16(v) => bytes(v),
            Self::I16(v) => bytes(v),
            Self::F32(v) => bytes(v),
        }
    }
}

/// How a device rounds the fractional texel position that weights trilinear filtering: to a
/// multiple of `2^-bits` (`VkPhysicalDeviceLimits::subTexelPrecisionBits`), truncating or to
/// the nearest (the specification allows either).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WeightPrecision {
    pub bits: u32,
    pub rounding: WeightRounding,
    /// Whether filtering an 8-bit (UNORM8) volume works in 8 bits, as some devices (lavapipe
    /// among them) do, and how: each interpolation stage's raw value truncated or rounded to
    /// an integer. No effect on other voxel types.
    pub eight_bit_stages: Option<WeightRounding>,
}

/// See [`WeightPrecision`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WeightRounding {
    Truncate,
    Nearest,
}

impl WeightPrecision {
    /// `fraction` in `[0, 1]` rounded to this precision.
    pub fn round(self, fraction: f64) -> f64 {
        let steps = f64::from(1u32 << self.bits.min(30));
        match self.rounding {
            WeightRounding::Truncate => (fraction * steps).floor() / steps,
            WeightRounding::Nearest => (fraction * steps).round() / steps,
        }
    }
}

/// A volume: dims, spacing, voxels and the window `[lo, hi]` that maps raw values to `s`.
///
/// A voxel's raw value is its stored value plus the volume's `origin` (0 unless a reader set
/// it): data far from zero against its own range (f64 samples of 1e12 + [0, 1]) is stored
/// in f32 relative to an origin near it, so that f32 keeps its precision where the values
/// differ instead of rounding them all to one number.
#[derive(Clone, Debug, PartialEq)]
pub struct Volume {
    dims: [u32; 3],
    spacing: [f64; 3],
    data: VoxelData,
    origin: f64,
    window: [f64; 2],
}

impl Volume {
    /// A volume whose window is the data's min and max (docs/MODEL.md §1's default).
    pub fn new(dims: [u32; 3], spacing: [f64; 3], data: VoxelData) -> Result<Self> {
        Self::with_origin(dims, spacing, data, 0.0)
    }

    /// [`Self::new`] for voxels stored relative to `origin` (raw value = stored + origin).
    pub fn with_origin(
        dims: [u32; 3],
        spacing: [f64; 3],
        data: VoxelData,
        origin: f64,
    ) -> Result<Self> {
        if !origin.is_finite() {
            return Err(Error::invalid(format!(
                "volume origin {origin} must be finite"
            )));
        }
        let count = dims
            .iter()
            .try_fold(1usize, |acc, &d| acc.checked_mul(d as usize))
            .ok_or_else(|| Error::invalid(format!("volume dims {dims:?} overflow")))?;
        if dims.contains(&0) {
            return Err(Error::invalid(format!(
                "volume dims {dims:?} contain a zero"
            )));
        }
        if count != data.len() {
            return Err(Error::invalid(format!(
                "volume dims {dims:?} need {count} voxels, the data has {}",
                data.len()
            )));
        }
        if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
            return Err(Error::invalid(format!(
                "volume spacing {spacing:?} must be positive and finite"
            )));
        }
        let mut volume = Self {
            dims,
            spacing,
            data,
            origin,
            window: [0.0, 1.0],
        };
        volume.window = volume.value_range();
        Ok(volume)
    }

    /// Replaces the window (the scene's `volume.window`). `lo = hi` is a threshold: `s = 1`
    /// where `v > lo`, else 0 (docs/MODEL.md §1).
    pub fn with_window(mut self, window: [f64; 2]) -> Result<Self> {
        if !window.iter().all(|w| w.is_finite()) {
            return Err(Error::invalid(format!(
                "volume window {window:?} must be two finite numbers"
            )));
        }
        if !(window[1] - window[0]).is_finite() {
            return Err(Error::invalid(format!(
                "volume window {window:?} is wider than f64 can hold (hi - lo overflows)"
            )));
        }
        self.window = window;
        Ok(self)
    }

    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    pub fn data(&self) -> &VoxelData {
        &self.data
    }

    pub fn window(&self) -> [f64; 2] {
        self.window
    }

    /// What is added to a stored value to give the raw value (the type's notes).
    pub fn origin(&self) -> f64 {
        self.origin
    }

    /// The raw value of voxel `index` (NaN past the end).
    #[inline]
    pub fn raw_value(&self, index: usize) -> f64 {
        self.data.value(index) + self.origin
    }

    /// The normalised scalar `s` of voxel `index` in memory order (0 past the end).
    #[inline]
    pub fn scalar_at(&self, index: usize) -> f64 {
        self.normalise_stored(self.data.value(index))
    }

    /// The smallest and largest finite raw value.
    pub fn value_range(&self) -> [f64; 2] {
        let (lo, hi) = (0..self.data.len())
            .map(|i| self.raw_value(i))
            .filter(|v| v.is_finite())
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
        if lo > hi {
            [0.0, 1.0]
        } else {
            [lo, hi]
        }
    }

    /// The box half-extent `h = E / (2 max(E))` of docs/MODEL.md §1: the volume is `[-h, h]`.
    pub fn half_extent(&self) -> DVec3 {
        // Spacings relative to the largest first, so that 1e308 (or 1e-300) keeps the box
        // finite and its proportions.
        let largest = self.spacing.iter().copied().fold(0.0, f64::max);
        let e = DVec3::new(
            f64::from(self.dims[0]) * (self.spacing[0] / largest),
            f64::from(self.dims[1]) * (self.spacing[1] / largest),
            f64::from(self.dims[2]) * (self.spacing[2] / largest),
        );
        e / (2.0 * e.max_element())
    }

    /// The normalised scalar `s` of voxel `(i, j, k)`: `clamp((v - lo) / (hi - lo), 0, 1)`;
    /// indices past the edge clamp to it.
    #[inline]
    pub fn scalar(&self, i: u32, j: u32, k: u32) -> f64 {
        let [nx, ny, nz] = self.dims;
        let (i, j, k) = (i.min(nx - 1), j.min(ny - 1), k.min(nz - 1));
        let index = (k as usize * ny as usize + j as usize) * nx as usize + i as usize;
        self.scalar_at(index)
    }

    /// Maps a raw value through the window; non-finite values map to the window's low end.
    /// Where `lo = hi` the division gives `±inf` (or NaN at `v = lo`), so the clamp makes the
    /// step docs/MODEL.md §1 defines as the limit of a narrowing window: 1 where `v > lo`, else 0.
    #[inline]
    pub fn normalise(&self, raw: f64) -> f64 {
        self.normalise_stored(raw - self.origin)
    }

    /// [`Self::normalise`] of a stored value: the window is moved to the origin first, so
    /// that values stored relative to it keep their precision.
    #[inline]
    fn normalise_stored(&self, stored: f64) -> f64 {
        let [lo, hi] = self.window;
        let s = (stored - (lo - self.origin)) / (hi - lo);
        if s.is_nan() {
            0.0
        } else {
            s.clamp(0.0, 1.0)
        }
    }

    /// Trilinear reconstruction of `s` at texture coordinate `t` in `[0,1]^3`, clamp-to-edge,
    /// voxel centres at `(i + 0.5) / n` (docs/MODEL.md §1). Interpolates raw values, then
    /// windows, as the GPU does (the window is affine, the clamp is applied after filtering).
    pub fn sample(&self, t: DVec3) -> f64 {
        self.sample_with(t, None)
    }

    /// [`Self::sample`] with the trilinear weights rounded as a device with `precision` rounds
    /// them (`None`: exact), to see what a device's filtering precision changes.
    pub fn sample_with(&self, t: DVec3, precision: Option<WeightPrecision>) -> f64 {
        let [nx, ny, _] = self.dims;
        let stored = |i: u32, j: u32, k: u32| {
            self.data
                .value((k as usize * ny as usize + j as usize) * nx as usize + i as usize)
        };
        // An 8-bit result per filtering stage, as a device filtering UNORM8 in 8-bit fixed
        // point gives it (llvmpipe: each lerp truncated to an integer).
        let stage = |value: f64| match (&self.data, precision) {
            (
                VoxelData::U8(_),
                Some(WeightPrecision {
                    eight_bit_stages: Some(rounding),
                    ..
                }),
            ) => match rounding {
                WeightRounding::Truncate => value.floor(),
                WeightRounding::Nearest => value.round(),
            },
            _ => value,
        };
        let value = trilinear(self.dims, t, precision, stored, |a, b, w| {
            stage(a + (b - a) * w)
        });
        self.normalise_stored(value)
    }
}

/// Trilinear interpolation on a grid of `dims` at texture coordinate `t` in `[0,1]^3`,
/// clamp-to-edge, voxel centres at `(i + 0.5) / n`, the weights rounded as `precision` says:
/// `at` gives a voxel's value, `lerp` blends two (x, then y, then z).
pub(crate) fn trilinear<T: Copy>(
    dims: [u32; 3],
    t: DVec3,
    precision: Option<WeightPrecision>,
    at: impl Fn(u32, u32, u32) -> T,
    lerp: impl Fn(T, T, f64) -> T,
) -> T {
    let mut base = [0u32; 3];
    let mut next = [0u32; 3];
    let mut frac = [0.0f64; 3];
    for axis in 0..3 {
        let n = dims[axis];
        let x = (t[axis] * f64::from(n) - 0.5).clamp(0.0, f64::from(n - 1));
        let i = (x.floor() as u32).min(n - 1);
        base[axis] = i;
        next[axis] = (i + 1).min(n - 1);
        frac[axis] = precision.map_or(x - f64::from(i), |p| p.round(x - f64::from(i)));
    }
    let [i0, j0, k0] = base;
    let [i1, j1, k1] = next;
    let [fx, fy, fz] = frac;
    let c00 = lerp(at(i0, j0, k0), at(i1, j0, k0), fx);
    let c10 = lerp(at(i0, j1, k0), at(i1, j1, k0), fx);
    let c01 = lerp(at(i0, j0, k1), at(i1, j0, k1), fx);
    let c11 = lerp(at(i0, j1, k1), at(i1, j1, k1), fx);
    lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz)
}

/// A volume read from a file, with what the reading has to say about it.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub volume: Volume,
    /// One line each, naming the file: a 4-D file of which the first volume is used, NaN or
    /// infinite voxels replaced, integers rounded to f32, ... The CLI prints them on stderr.
    pub warnings: Vec<String>,
    /// `"NIfTI-1"`, `"NRRD"` or `"raw"`.
    pub format: &'static str,
    /// The sample type the file stores (the volume's [`VoxelData`] may differ: see
    /// docs/FORMATS.md).
    pub file_type: raw::SampleType,
    /// `(slope, inter)` applied to the stored values (NIfTI's `scl_slope`/`scl_inter`), where set.
    pub scaling: Option<(f64, f64)>,
}

/// What a volume file's header says, read without its data: enough to refuse a volume a
/// device cannot hold before reading gigabytes, and to know every file reading it opens.
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    pub dims: [u32; 3],
    /// The sample type the file stores.
    pub stored: raw::SampleType,
    /// `(slope, inter)` the reader will apply, where set.
    pub scaling: Option<(f64, f64)>,
    /// The files reading opens: the header, and a detached data file or sidecar.
    pub files: Vec<std::path::PathBuf>,
}

impl Probe {
    /// The smallest GPU encoding the volume can get (docs/FORMATS.md's mapping: integers with
    /// integral scaling may narrow to the range of their values, which only reading tells),
    /// so a volume refused by it is refused whatever its values.
    pub fn smallest_encoding(&self) -> texture::TexelEncoding {
        use raw::SampleType as S;
        let (slope, inter) = self.scaling.unwrap_or((1.0, 0.0));
        let integral = slope.fract() == 0.0 && inter.fract() == 0.0;
        let smallest = match self.stored {
            S::U8 if integral => VoxelData::U8(Vec::new()),
            S::U16 | S::I16 | S::I8 | S::U32 | S::I32 if integral => VoxelData::U16(Vec::new()),
            _ => VoxelData::F32(Vec::new()),
        };
        texture::TexelEncoding::of(&smallest)
    }
}

/// Reads the header of a volume file by its extension (see [`load`]), not its data.
pub fn probe(path: &std::path::Path) -> Result<Probe> {
    match Format::of(path) {
        Some(Format::Raw) => raw::probe(path),
        Some(Format::Nifti) => nifti::probe(path),
        Some(Format::Nrrd) => nrrd::probe(path),
        None => Err(unknown_format(path)),
    }
}

/// The volume formats, by file name.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// `.raw` with a `.json` sidecar (docs/MODEL.md §1).
    Raw,
    /// `.nii` or `.nii.gz`.
    Nifti,
    /// `.nrrd`, or `.nhdr` with detached data.
    Nrrd,
}

impl Format {
    /// The format a file name says, by its extension (case-insensitive).
    pub fn of(path: &std::path::Path) -> Option<Self> {
        let name = path.file_name()?.to_string_lossy().to_lowercase();
        if name.ends_with(".raw") {
            Some(Self::Raw)
        } else if name.ends_with(".nii") || name.ends_with(".nii.gz") {
            Some(Self::Nifti)
        } else if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
            Some(Self::Nrrd)
        } else {
            None
        }
    }
}

/// Reads a volume file by its extension: `.raw` (with its `.json` sidecar), `.nii`, `.nii.gz`,
/// `.nrrd` or `.nhdr`. Every failure is one [`Error::File`] line naming the file.
pub fn load(path: &std::path::Path) -> Result<Loaded> {
    match Format::of(path) {
        Some(Format::Raw) => raw::read(path),
        Some(Format::Nifti) => nifti::read(path),
        Some(Format::Nrrd) => nrrd::read(path),
        None => Err(unknown_format(path)),
    }
}

fn unknown_format(path: &std::path::Path) -> Error {
    Error::file(
        path,
        "unknown volume format (expected .raw with a .json sidecar, .nii, .nii.gz, .nrrd or .nhdr)",
    )
}

/// [`load`], keeping the volume and its warnings (print them: `dvr: warning: {w}`).
pub fn open_with_warnings(path: &std::path::Path) -> Result<(Volume, Vec<String>)> {
    load(path).map(|loaded| (loaded.volume, loaded.warnings))
}

/// [`load`]'s volume alone; the warnings are dropped (see [`open_with_warnings`]).
pub fn open(path: &std::path::Path) -> Result<Volume> {
    load(path).map(|loaded| loaded.volume)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_origin_keeps_raw_values_windows_and_scalars() {
        let origin = 1e12;
        let volume = Volume::with_origin(
            [3, 1, 1],
            [1.0; 3],
            VoxelData::F32(vec![-0.5, 0.0, 0.5]),
            origin,
        )
        .expect("volume");
        assert_eq!(volume.value_range(), [origin - 0.5, origin + 0.5]);
        assert_eq!(volume.raw_value(2), origin + 0.5);
        assert_eq!(
            [0, 1, 2].map(|i| volume.scalar_at(i)),
            [0.0, 0.5, 1.0],
            "scalars measured from the origin, not rounded at 1e12"
        );
        assert_eq!(volume.normalise(origin + 0.25), 0.75);
        let narrowed = volume
            .clone()
            .with_window([origin, origin + 0.5])
            .expect("window");
        assert_eq!(narrowed.scalar(1, 0, 0), 0.0);
        assert_eq!(narrowed.sample(DVec3::new(0.75, 0.5, 0.5)), 0.75);
        assert!(
            Volume::with_origin([1, 1, 1], [1.0; 3], VoxelData::F32(vec![0.0]), f64::NAN).is_err()
        );
    }

    /// Two u8 voxels along x, 0 and 255, window [0, 255], and a point whose weight between
    /// them, `x = 2 t - 0.5 = 0.25 + 1/1024`, lies between two 8-bit steps.
    fn two_voxels() -> (Volume, DVec3) {
        let volume = Volume::new([2, 1, 1], [1.0; 3], VoxelData::U8(vec![0, 255]))
            .and_then(|v| v.with_window([0.0, 255.0]))
            .expect("volume");
        (volume, DVec3::new((0.75 + 1.0 / 1024.0) / 2.0, 0.5, 0.5))
    }

    /// The raw value there with 8-bit weights.
    fn quarter(weights: WeightRounding, stages: Option<WeightRounding>) -> f64 {
        let (volume, t) = two_voxels();
        let precision = WeightPrecision {
            bits: 8,
            rounding: weights,
            eight_bit_stages: stages,
        };
        volume.sample_with(t, Some(precision)) * 255.0
    }

    #[test]
    fn eight_bit_filtering_rounds_weights_then_each_stage() {
        use WeightRounding::{Nearest, Truncate};
        // Weight 0.25 + 1/1024: 64/256 truncated, 64/256 to the nearest (64.25 steps).
        assert!((quarter(Truncate, None) - 63.75).abs() < 1e-9);
        assert!((quarter(Nearest, None) - 63.75).abs() < 1e-9);
        // 63.75 in 8 bits: 63 truncated, 64 to the nearest.
        assert!((quarter(Truncate, Some(Truncate)) - 63.0).abs() < 1e-9);
        assert!((quarter(Truncate, Some(Nearest)) - 64.0).abs() < 1e-9);
        // Exact weights and no 8-bit stages: the trilinear value itself.
        let (volume, t) = two_voxels();
        assert!((volume.sample(t) * 255.0 - 255.0 * (0.25 + 1.0 / 1024.0)).abs() < 1e-9);
    }
}

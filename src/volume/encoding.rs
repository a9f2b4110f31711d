//! How a volume's voxels are stored as texels (docs/CONVENTIONS.md): u8 -> R8_UNORM,
//! u16 -> R16_UNORM, f32 -> R32_SFLOAT, and i16 -> R16_UNORM biased by 32768. The bias keeps
//! every value exact (R16_SNORM would merge -32768 and -32767) and is undone by the affine
//! value mapping, which linear filtering commutes with. Shared by the single 3D image
//! (`texture`) and the brick pool (`pool`).

use ash::vk;

use super::{Volume, VoxelData};

/// How far above the low end's texel value (relative to it, or absolute below 1) the step of a
/// `lo = hi` window sits: far above f32 rounding and UNORM conversion error (about 2^-24),
/// below a 16-bit texel's quantum (2^-16).
pub const STEP_MARGIN: f64 = 1.0 / (1u64 << 20) as f64;

/// How a voxel type is stored on the GPU: `raw = texel * raw_scale + raw_offset`, where
/// `texel` is what the sampler returns (UNORM in `[0,1]`, float as is).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TexelEncoding {
    pub format: vk::Format,
    pub bytes: u64,
    pub raw_scale: f64,
    pub raw_offset: f64,
    /// The volume's origin (raw = stored + origin; [`Volume`]): f32 texels are
    /// `(stored - (raw_offset - stored_origin)) / raw_scale`.
    pub stored_origin: f64,
}

impl TexelEncoding {
    /// The encoding of a voxel type.
    pub fn of(data: &VoxelData) -> Self {
        let (format, bytes, raw_scale, raw_offset) = match data {
            VoxelData::U8(_) => (vk::Format::R8_UNORM, 1, 255.0, 0.0),
            VoxelData::U16(_) => (vk::Format::R16_UNORM, 2, 65535.0, 0.0),
            VoxelData::I16(_) => (vk::Format::R16_UNORM, 2, 65535.0, -32768.0),
            VoxelData::F32(_) => (vk::Format::R32_SFLOAT, 4, 1.0, 0.0),
        };
        Self {
            format,
            bytes,
            raw_scale,
            raw_offset,
            stored_origin: 0.0,
        }
    }
}

impl TexelEncoding {
    /// How `volume` is stored: as [`Self::of`] its voxel type, except f32 voxels far from
    /// their window, which are re-centred and scaled to it in f64 first (`texel = (v - lo) /
    /// (hi - lo)`, or `v - lo` for a `lo = hi` window), so that filtering and the window's
    /// map keep the window's precision in f32: an offset large against the window's width
    /// (1e6 + [0, 1] loses 0.06 of the width otherwise), or a width f32 cannot work in
    /// (1e-38, 1e38). Elsewhere the texels are the voxels, bit for bit.
    ///
    /// Voxels stored relative to an origin ([`Volume`]) are measured from it: their texels
    /// are the stored values where the window is near the origin, and the window's map takes
    /// the origin in (`raw_offset`).
    pub fn of_volume(volume: &Volume) -> Self {
        let mut encoding = Self::of(volume.data());
        if let VoxelData::F32(_) = volume.data() {
            let origin = volume.origin();
            encoding.stored_origin = origin;
            encoding.raw_offset = origin;
            let [lo, hi] = volume.window();
            let width = hi - lo;
            let far = (lo - origin).abs().max((hi - origin).abs()) > RECENTRE_OFFSET * width;
            if width.is_finite() && (far || !(1e-30..=1e30).contains(&width)) {
                encoding.raw_offset = lo;
                encoding.raw_scale = if width > 0.0 { width } else { 1.0 };
            }
        }
        encoding
    }

    /// What is subtracted from a stored f32 voxel before the scale: `raw_offset` measured
    /// from the origin.
    fn stored_shift(&self) -> f64 {
        self.raw_offset - self.stored_origin
    }

    /// Whether f32 texels are re-centred voxels ([`Self::of_volume`]).
    fn recentred(&self) -> bool {
        self.format == vk::Format::R32_SFLOAT && (self.stored_shift(), self.raw_scale) != (0.0, 1.0)
    }

    /// Turns little-endian f32 voxels into texels, in place.
    pub(super) fn encode_f32(&self, bytes: &mut [u8]) {
        if self.recentred() {
            let shift = self.stored_shift();
            for word in bytes.chunks_exact_mut(4) {
                let v = f64::from(f32::from_le_bytes([word[0], word[1], word[2], word[3]]));
                let texel = ((v - shift) / self.raw_scale) as f32;
                word.copy_from_slice(&texel.to_le_bytes());
            }
        }
    }

    /// The inverse of [`Self::encode_f32`] (for read-back): stored values.
    pub(super) fn decode_f32(&self, texels: Vec<f32>) -> Vec<f32> {
        if !self.recentred() {
            return texels;
        }
        let shift = self.stored_shift();
        texels
            .into_iter()
            .map(|t| (f64::from(t) * self.raw_scale + shift) as f32)
            .collect()
    }
}

/// How many window widths an f32 volume's window may lie from 0 before its voxels are
/// re-centred on upload: at 1024 widths, f32 filtering keeps the window to 2^-14.
const RECENTRE_OFFSET: f64 = 1024.0;

/// i16 two's complement <-> u16 biased by 32768: flip the sign bit of each little-endian word.
pub(super) fn flip_sign_bits(bytes: &mut [u8]) {
    for high in bytes.iter_mut().skip(1).step_by(2) {
        *high ^= 0x80;
    }
}

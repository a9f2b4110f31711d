//! The volume as a `VK_IMAGE_TYPE_3D` image at its stored precision, uploaded through a staging
//! buffer in slabs, and the linear clamp-to-edge sampler docs/MODEL.md §1 reconstructs with.
//!
//! Formats (docs/CONVENTIONS.md): u8 -> R8_UNORM, u16 -> R16_UNORM, f32 -> R32_SFLOAT, and
//! i16 -> R16_UNORM biased by 32768. The bias keeps every value exact (R16_SNORM would merge
//! -32768 and -32767) and is undone by the affine value mapping, which linear filtering
//! commutes with.

use std::sync::Arc;

use ash::vk;
use glam::DVec3;

use super::{Volume, VoxelData};
use crate::error::{Error, Result};
use crate::vulkan::staging::{
    read_back_sampled, upload_rows, RowLayout, StagingRing, DEFAULT_STAGING_BUDGET,
};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler, SharedTexture};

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
    fn decode_f32(&self, texels: Vec<f32>) -> Vec<f32> {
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

/// Options of the upload.
#[derive(Clone, Copy, Debug)]
pub struct UploadOptions {
    /// The most bytes of staging memory the upload uses at once.
    pub staging_budget: u64,
}

impl Default for UploadOptions {
    fn default() -> Self {
        Self {
            staging_budget: DEFAULT_STAGING_BUDGET,
        }
    }
}

/// A volume on the GPU.
pub struct VolumeTexture {
    // Shared with the renderers that sample them, so that dropping the texture while they
    // live leaves them sampling (docs/EMBEDDING.md, lifetimes).
    image: Arc<Image>,
    sampler: Arc<Sampler>,
    encoding: TexelEncoding,
    voxel_type: &'static str,
    window: [f64; 2],
    dims: [u32; 3],
    spacing: [f64; 3],
    half_extent: DVec3,
}

impl VolumeTexture {
    /// Checks that the device can hold `volume`, then uploads it.
    pub fn upload(ctx: &Context, volume: &Volume, options: UploadOptions) -> Result<Self> {
        let dims = volume.dims();
        let encoding = TexelEncoding::of_volume(volume);
        check_device_can_hold(ctx, dims, &encoding)?;
        let desc = ImageDesc::new_3d(encoding.format, dims)
            .usage(
                vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_DST
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            )
            .role(Role::Volume);
        let image = Image::new(ctx, desc, "volume")?;
        let layout = RowLayout::of_image(&image, encoding.bytes);
        let source = volume.data().as_bytes();
        let is_biased = matches!(volume.data(), VoxelData::I16(_));
        upload_rows(
            ctx,
            &image,
            layout,
            options.staging_budget,
            Access::Nothing,
            Access::ShaderSampled,
            |first_row, staging| {
                let start = (first_row * layout.row_bytes) as usize;
                let chunk = source
                    .get(start..start + staging.len())
                    .ok_or_else(|| Error::invalid("volume data shorter than its dims"))?;
                staging.copy_from_slice(chunk);
                if is_biased {
                    flip_sign_bits(staging);
                }
                encoding.encode_f32(staging);
                Ok(())
            },
        )?;
        Ok(Self {
            image: Arc::new(image),
            sampler: Arc::new(Sampler::linear_clamp(ctx, "volume sampler")?),
            encoding,
            voxel_type: volume.data().type_name(),
            window: volume.window(),
            dims,
            spacing: volume.spacing(),
            half_extent: volume.half_extent(),
        })
    }

    /// Records the replacement of the voxels by `volume`'s into `cmd`, a host's frame, through
    /// slot `frame_index` of `staging` (from [`Self::staging_ring`]): for a volume that changes over time. The copy waits for
    /// earlier frames' reads of the volume, and later reads wait for the copy. `volume` must
    /// have this texture's dims, voxel type and window (renderers keep the window's mapping
    /// and the box from when they were made); anything else needs a new texture and renderer.
    ///
    /// # Safety
    /// `cmd` is recording outside a rendering scope on the
    /// queue the volume's readers use, the frame that last used the slot has completed, and
    /// the texture and `staging` outlive the commands.
    pub unsafe fn cmd_update(
        &mut self,
        cmd: vk::CommandBuffer,
        staging: &mut StagingRing,
        frame_index: usize,
        volume: &Volume,
    ) -> Result<()> {
        let same = volume.dims() == self.dims
            && volume.data().type_name() == self.voxel_type
            && volume.window() == self.window
            && volume.spacing() == self.spacing;
        if !same {
            return Err(Error::invalid(format!(
                "a {:?} {} volume with window {:?} cannot replace this {:?} {} texture with window {:?}: make a new texture and renderer",
                volume.dims(),
                volume.data().type_name(),
                volume.window(),
                self.dims,
                self.voxel_type,
                self.window
            )));
        }
        let encoding = self.encoding;
        let source = volume.data().as_bytes();
        let biased = matches!(volume.data(), VoxelData::I16(_));
        // SAFETY: forwarded from the caller.
        unsafe {
            staging.cmd_upload(cmd, frame_index, &self.image, |slot| {
                let bytes = slot
                    .get_mut(..source.len())
                    .ok_or_else(|| Error::invalid("the staging slot is smaller than the volume"))?;
                bytes.copy_from_slice(source);
                if biased {
                    flip_sign_bits(bytes);
                }
                encoding.encode_f32(bytes);
                Ok(())
            })
        }
    }

    /// Staging for [`Self::cmd_update`]: one whole-volume slot per frame in flight, in
    /// host-visible memory (`frames_in_flight` times the volume's size).
    pub fn staging_ring(&self, ctx: &Context, frames_in_flight: u32) -> Result<StagingRing> {
        StagingRing::new(ctx, self.gpu_bytes(), frames_in_flight, "volume")
    }

    /// Reads the voxels back, in the type they were uploaded from (for tests and checks).
    pub fn read_back(&self, ctx: &Context, options: UploadOptions) -> Result<VoxelData> {
        let mut bytes = read_back_sampled(
            ctx,
            &self.image,
            self.encoding.bytes,
            options.staging_budget,
        )?;
        let data = match self.voxel_type {
            "u8" => VoxelData::U8(bytes),
            "u16" => VoxelData::U16(from_le_words(&bytes, u16::from_le_bytes)),
            "i16" => {
                flip_sign_bits(&mut bytes);
                VoxelData::I16(from_le_words(&bytes, i16::from_le_bytes))
            }
            _ => VoxelData::F32(
                self.encoding
                    .decode_f32(from_le_words(&bytes, f32::from_le_bytes)),
            ),
        };
        Ok(data)
    }

    pub fn image(&self) -> &Image {
        &self.image
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// The image and sampler, shared: what a renderer holds so that it never samples a
    /// destroyed volume.
    pub(crate) fn share(&self) -> SharedTexture {
        SharedTexture {
            _image: Arc::clone(&self.image),
            _sampler: Arc::clone(&self.sampler),
        }
    }

    pub fn encoding(&self) -> TexelEncoding {
        self.encoding
    }

    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    pub fn window(&self) -> [f64; 2] {
        self.window
    }

    /// Voxel spacing, as in the volume file.
    pub fn spacing(&self) -> [f64; 3] {
        self.spacing
    }

    /// The box half-extent `h` of docs/MODEL.md §1: the volume occupies `[-h, h]`.
    pub fn half_extent(&self) -> DVec3 {
        self.half_extent
    }

    /// `(t0, k)` with `s = clamp((texel - t0) * k, 0, 1)`: the storage encoding and the window
    /// in one affine map, applied after filtering (as the CPU reference does); `t0` is the
    /// texel value of the window's low end.
    ///
    /// A window with `lo = hi` (given so, or a constant volume's default) is the limit of a
    /// narrowing window, a step: `s = 1` where `v > lo`, else 0 (docs/MODEL.md §1). `k` is then
    /// the largest float, and `t0` sits [`STEP_MARGIN`] (relative) above `lo`'s texel so that
    /// voxels equal to `lo` stay at 0 through the device's texel conversion and filtering.
    pub fn scalar_mapping(&self) -> [f32; 2] {
        let [lo, hi] = self.window;
        let e = self.encoding;
        let t0 = (lo - e.raw_offset) / e.raw_scale;
        if hi == lo {
            let margin = STEP_MARGIN * t0.abs().max(1.0);
            return [(t0 + margin) as f32, f32::MAX];
        }
        [t0 as f32, (e.raw_scale / (hi - lo)) as f32]
    }

    /// Bytes of device memory the voxels take.
    pub fn gpu_bytes(&self) -> u64 {
        volume_bytes(self.dims, &self.encoding)
    }
}

fn volume_bytes(dims: [u32; 3], encoding: &TexelEncoding) -> u64 {
    dims.iter().map(|&d| u64::from(d)).product::<u64>() * encoding.bytes
}

/// i16 two's complement <-> u16 biased by 32768: flip the sign bit of each little-endian word.
pub(super) fn flip_sign_bits(bytes: &mut [u8]) {
    for high in bytes.iter_mut().skip(1).step_by(2) {
        *high ^= 0x80;
    }
}

fn from_le_words<T, const N: usize>(bytes: &[u8], convert: fn([u8; N]) -> T) -> Vec<T> {
    bytes
        .chunks_exact(N)
        .map(|c| {
            let mut word = [0u8; N];
            word.copy_from_slice(c);
            convert(word)
        })
        .collect()
}

/// The dimension limit, the format's support (sampled, linear filter, transfer) and the memory
/// of the device, checked before anything is allocated.
pub fn check_device_can_hold(
    ctx: &Context,
    dims: [u32; 3],
    encoding: &TexelEncoding,
) -> Result<()> {
    let what = || format!("a {}x{}x{} volume", dims[0], dims[1], dims[2]);
    let max = ctx.limits().max_image_dimension3_d;
    if dims.iter().any(|&d| d > max) {
        return Err(Error::DeviceLimit {
            what: what(),
            reason: format!("maxImageDimension3D is {max} (bricking is not implemented yet)"),
        });
    }
    let features = ctx.format_features(encoding.format);
    let needed = [
        (vk::FormatFeatureFlags::SAMPLED_IMAGE, "sampling"),
        (
            vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR,
            "linear filtering",
        ),
        (vk::FormatFeatureFlags::TRANSFER_DST, "transfer"),
    ];
    if let Some((_, feature)) = needed.iter().find(|(flag, _)| !features.contains(*flag)) {
        return Err(Error::FormatUnsupported {
            format: encoding.format,
            feature,
        });
    }
    let bytes = volume_bytes(dims, encoding);
    // SAFETY: valid physical device; the query has no other preconditions.
    let properties = unsafe {
        ctx.instance().get_physical_device_image_format_properties(
            ctx.physical_device(),
            encoding.format,
            vk::ImageType::TYPE_3D,
            vk::ImageTiling::OPTIMAL,
            vk::ImageUsageFlags::SAMPLED
                | vk::ImageUsageFlags::TRANSFER_DST
                | vk::ImageUsageFlags::TRANSFER_SRC,
            vk::ImageCreateFlags::empty(),
        )
    }
    .map_err(|result| Error::DeviceLimit {
        what: what(),
        reason: format!("the format's image properties are unavailable ({result})"),
    })?;
    if bytes > properties.max_resource_size {
        return Err(Error::DeviceLimit {
            what: what(),
            reason: format!(
                "it needs {} MiB, the largest 3D image is {} MiB",
                bytes >> 20,
                properties.max_resource_size >> 20
            ),
        });
    }
    let memory = ctx.device_local_bytes();
    if bytes > memory {
        return Err(Error::DeviceLimit {
            what: what(),
            reason: format!(
                "it needs {} MiB, the device has {} MiB",
                bytes >> 20,
                memory >> 20
            ),
        });
    }
    Ok(())
}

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

use super::bricks::BrickSize;
pub use super::capacity::check_device_can_hold;
use super::capacity::volume_bytes;
use super::encoding::flip_sign_bits;
pub use super::encoding::{TexelEncoding, STEP_MARGIN};
use super::pool::BrickPool;
use super::{Volume, VoxelData};
use crate::error::{Error, Result};
use crate::vulkan::staging::{
    read_back_sampled, upload_rows, RowLayout, StagingRing, DEFAULT_STAGING_BUDGET,
};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler, SharedTexture};

/// Options of the upload.
#[derive(Clone, Copy, Debug)]
pub struct UploadOptions {
    /// The most bytes of staging memory the upload uses at once.
    pub staging_budget: u64,
    /// Keep the volume as bricks of this size in a pool ([`BrickPool`]) rather than one 3D
    /// image: renderers sample it through the page table, and the volume's axes may exceed
    /// `maxImageDimension3D`.
    pub bricks: Option<BrickSize>,
    /// With `bricks`, the most slots the pool has: fewer than the volume's bricks makes a
    /// pool with none resident, which the caller fills group by group
    /// ([`BrickPool::load`] through [`VolumeTexture::bricks_mut`]); `None`: every brick.
    pub pool_slots: Option<u64>,
}

impl Default for UploadOptions {
    fn default() -> Self {
        Self {
            staging_budget: DEFAULT_STAGING_BUDGET,
            bricks: None,
            pool_slots: None,
        }
    }
}

/// A volume on the GPU: one 3D image, or bricks in a pool ([`Self::bricks`]).
pub struct VolumeTexture {
    // Shared with the renderers that sample them, so that dropping the texture while they
    // live leaves them sampling (docs/EMBEDDING.md, lifetimes). For a bricked volume, the
    // pool's.
    image: Arc<Image>,
    sampler: Arc<Sampler>,
    bricks: Option<BrickPool>,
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
        if let Some(size) = options.bricks {
            let count = super::bricks::BrickLayout::new(dims, size).levels()[0].count();
            let pool = match options.pool_slots {
                Some(slots) if slots < count => BrickPool::with_capacity(ctx, volume, size, slots)?,
                _ => BrickPool::upload(ctx, volume, size)?,
            };
            let storage = pool.shared_pool();
            return Ok(Self::holding(volume, encoding, storage, Some(pool)));
        }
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
        let sampler = Sampler::linear_clamp(ctx, "volume sampler")?;
        let storage = (Arc::new(image), Arc::new(sampler));
        Ok(Self::holding(volume, encoding, storage, None))
    }

    /// The texture of `volume`, its texels in `encoding` held by `image` (sampled with
    /// `sampler`): the volume itself, or the pool of `bricks`.
    fn holding(
        volume: &Volume,
        encoding: TexelEncoding,
        (image, sampler): (Arc<Image>, Arc<Sampler>),
        bricks: Option<BrickPool>,
    ) -> Self {
        Self {
            image,
            sampler,
            bricks,
            encoding,
            voxel_type: volume.data().type_name(),
            window: volume.window(),
            dims: volume.dims(),
            spacing: volume.spacing(),
            half_extent: volume.half_extent(),
        }
    }

    /// The bricks and page table, for a volume uploaded as bricks ([`UploadOptions::bricks`]):
    /// [`Self::image`] is then their pool, sampled through the page table.
    pub fn bricks(&self) -> Option<&BrickPool> {
        self.bricks.as_ref()
    }

    /// [`Self::bricks`], to load another group of bricks into a pool smaller than the volume.
    pub fn bricks_mut(&mut self) -> Option<&mut BrickPool> {
        self.bricks.as_mut()
    }

    /// The extent of [`Self::image`]: the volume's dims, or the pool's for a bricked volume.
    pub fn image_dims(&self) -> [u32; 3] {
        let e = self.image.extent();
        [e.width, e.height, e.depth]
    }

    /// Refuses what only a single 3D image can do (`what`) for a bricked volume.
    fn single_image(&self, what: &str) -> Result<()> {
        match self.bricks {
            Some(_) => Err(Error::invalid(format!(
                "{what} needs the volume in one 3D image, and this one is bricked (upload it with bricks: None)"
            ))),
            None => Ok(()),
        }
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
        self.single_image("replacing the voxels")?;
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
        self.single_image("reading the voxels back")?;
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

    /// Bytes of device memory the voxels take (a bricked volume's pool and page table).
    pub fn gpu_bytes(&self) -> u64 {
        match &self.bricks {
            Some(pool) => pool.gpu_bytes(),
            None => volume_bytes(self.dims, &self.encoding),
        }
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

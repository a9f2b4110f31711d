//! The transfer function as a 1D lookup texture, rebuilt without touching the volume.
//!
//! Entry `i` holds the function at `s = i / (N - 1)`: colour in RGB and, in A, the optical
//! depth of one opacity unit `-ln(1 - a)` computed in f64. Storing the optical depth rather
//! than `a` keeps tiny opacities exact through opacity correction on the GPU, where
//! `1 - (1 - a)^k` in fp32 would cancel; `a = 1` is stored as a huge finite depth so filtering
//! never mixes an infinity. Shaders look up `u = (s (N - 1) + 0.5) / N` so that entries sit
//! at texel centres.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use ash::vk;

use super::{optical_depth_per_unit, TransferFunction};
use crate::error::{Error, Result};
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::staging::{upload_rows, RowLayout};
use crate::vulkan::{Access, Buffer, BufferDesc, Context, Image, ImageDesc, Sampler};

/// Default number of table entries.
pub const DEFAULT_TABLE_SIZE: u32 = 4096;

/// The optical depth stored for `a = 1`: opaque after any distance a renderer steps.
const OPAQUE_DEPTH_F32: f32 = 1.0e30;
/// The same for half-float tables (their largest finite value is 65504).
const OPAQUE_DEPTH_F16: f32 = 6.0e4;

/// The transfer-function lookup texture.
pub struct TransferTexture {
    image: Image,
    sampler: Sampler,
    size: u32,
    // The opacity unit the table's optical depths refer to, as f64 bits, shared with the
    // renderers made with this table so that an update reaches their next frame.
    opacity_unit: Arc<AtomicU64>,
}

impl TransferTexture {
    /// A table of `size` entries (at least 2) holding `tf`. RGBA32F where it can be linearly
    /// filtered, else RGBA16F.
    pub fn new(ctx: &Context, tf: &TransferFunction, size: u32) -> Result<Self> {
        if size < 2 || size > ctx.limits().max_image_dimension1_d {
            return Err(Error::invalid(format!(
                "transfer table size {size} must lie in [2, {}]",
                ctx.limits().max_image_dimension1_d
            )));
        }
        let needed = vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR
            | vk::FormatFeatureFlags::TRANSFER_DST;
        let format = [
            vk::Format::R32G32B32A32_SFLOAT,
            vk::Format::R16G16B16A16_SFLOAT,
        ]
        .into_iter()
        .find(|&f| ctx.format_features(f).contains(needed))
        .ok_or(Error::FormatUnsupported {
            format: vk::Format::R16G16B16A16_SFLOAT,
            feature: "linear filtering of a transfer table",
        })?;
        let desc = ImageDesc::new_1d(format, size)
            .usage(vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST);
        let mut texture = Self {
            image: Image::new(ctx, desc, "transfer function")?,
            sampler: Sampler::linear_clamp(ctx, "transfer sampler")?,
            size,
            opacity_unit: Arc::new(AtomicU64::new(tf.opacity_unit().to_bits())),
        };
        texture.write(ctx, tf, Access::Nothing)?;
        Ok(texture)
    }

    /// Replaces the table's contents with `tf`, submitting to the context's queue and waiting
    /// (the headless path; a host records [`Self::cmd_update`] into its frame instead). Sound
    /// while every frame that reads the table was submitted to that same queue: the upload's
    /// barrier orders the copy after their reads.
    pub fn update(&mut self, ctx: &Context, tf: &TransferFunction) -> Result<()> {
        self.write(ctx, tf, Access::ShaderSampled)?;
        self.opacity_unit
            .store(tf.opacity_unit().to_bits(), Ordering::Relaxed);
        Ok(())
    }

    /// Records the replacement of the table's contents by `tf` into `cmd`, a host's frame,
    /// through slot `frame_index` of `staging`: the copy waits for earlier frames' reads of
    /// the table, and later reads (this frame's renderers) wait for the copy. Renderers made
    /// with this table use `tf`'s opacity unit from their next `prepare` on: update, then
    /// prepare, then draw.
    ///
    /// # Safety
    /// `cmd` is recording on the table's device outside a rendering scope, on the queue the
    /// frames that read the table go to; the frame that last used slot `frame_index` has
    /// completed; the table and `staging` outlive the commands.
    pub unsafe fn cmd_update(
        &mut self,
        cmd: vk::CommandBuffer,
        staging: &mut UpdateStaging,
        frame_index: usize,
        tf: &TransferFunction,
    ) -> Result<()> {
        let bytes = self.table_bytes(tf);
        let slots = staging.slots.len();
        let slot = staging.slots.get_mut(frame_index).ok_or_else(|| {
            Error::invalid(format!(
                "frame index {frame_index} is not below the staging ring's {slots} slots"
            ))
        })?;
        slot.write(&bytes)?;
        let device = staging.ctx.device();
        let image = self.image.raw();
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                    .layer_count(1),
            )
            .image_extent(self.image.extent());
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_image_barriers(
                device,
                cmd,
                &[image_barrier(
                    image,
                    Access::ShaderSampled,
                    Access::TransferWrite,
                )],
            );
            device.cmd_copy_buffer_to_image(
                cmd,
                slot.raw(),
                image,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
            );
            cmd_image_barriers(
                device,
                cmd,
                &[image_barrier(
                    image,
                    Access::TransferWrite,
                    Access::ShaderSampled,
                )],
            );
        }
        self.opacity_unit
            .store(tf.opacity_unit().to_bits(), Ordering::Relaxed);
        Ok(())
    }

    /// The table's texels for `tf`, as the image stores them.
    fn table_bytes(&self, tf: &TransferFunction) -> Vec<u8> {
        let table = table_entries(tf, self.size, self.image.format());
        let is_f32 = self.image.format() == vk::Format::R32G32B32A32_SFLOAT;
        table
            .iter()
            .flatten()
            .flat_map(|&v| {
                if is_f32 {
                    v.to_le_bytes().to_vec()
                } else {
                    half::f16::from_f32(v).to_le_bytes().to_vec()
                }
            })
            .collect()
    }

    fn write(&mut self, ctx: &Context, tf: &TransferFunction, from: Access) -> Result<()> {
        let bytes = self.table_bytes(tf);
        let texel_bytes = if self.image.format() == vk::Format::R32G32B32A32_SFLOAT {
            16
        } else {
            8
        };
        let layout = RowLayout::of_image(&self.image, texel_bytes);
        upload_rows(
            ctx,
            &self.image,
            layout,
            layout.total_bytes(),
            from,
            Access::ShaderSampled,
            |_, staging| {
                staging.copy_from_slice(&bytes);
                Ok(())
            },
        )
    }

    pub fn image(&self) -> &Image {
        &self.image
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// Number of entries.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// The opacity unit the stored optical depths refer to.
    pub fn opacity_unit(&self) -> f64 {
        f64::from_bits(self.opacity_unit.load(Ordering::Relaxed))
    }

    /// The opacity unit as renderers follow it across updates.
    pub(crate) fn shared_opacity_unit(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.opacity_unit)
    }
}

/// Host-visible staging for transfer-table updates recorded into a host's frames
/// ([`TransferTexture::cmd_update`]): one slot per frame in flight, so an update never
/// overwrites what a pending frame's copy still reads.
pub struct UpdateStaging {
    ctx: Context,
    slots: Vec<Buffer>,
}

impl UpdateStaging {
    /// `frames_in_flight` slots, each large enough for `table`.
    pub fn new(ctx: &Context, table: &TransferTexture, frames_in_flight: u32) -> Result<Self> {
        let texel_bytes: u64 = if table.image.format() == vk::Format::R32G32B32A32_SFLOAT {
            16
        } else {
            8
        };
        let slots = (0..frames_in_flight.max(1))
            .map(|frame| {
                Buffer::new(
                    ctx,
                    BufferDesc::upload(
                        u64::from(table.size) * texel_bytes,
                        vk::BufferUsageFlags::TRANSFER_SRC,
                    ),
                    &format!("transfer table staging, frame {frame}"),
                )
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            ctx: ctx.clone(),
            slots,
        })
    }
}

/// The table's entries `[r, g, b, -ln(1 - a)]` at `s = i / (size - 1)`.
pub fn table_entries(tf: &TransferFunction, size: u32, format: vk::Format) -> Vec<[f32; 4]> {
    let opaque = if format == vk::Format::R32G32B32A32_SFLOAT {
        OPAQUE_DEPTH_F32
    } else {
        OPAQUE_DEPTH_F16
    };
    (0..size)
        .map(|i| {
            let s = f64::from(i) / f64::from(size - 1);
            let [r, g, b, a] = tf.evaluate(s);
            let depth = optical_depth_per_unit(a);
            let depth = if depth.is_finite() {
                (depth as f32).min(opaque)
            } else {
                opaque
            };
            [r as f32, g as f32, b as f32, depth]
        })
        .collect()
}

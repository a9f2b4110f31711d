//! The classified volume of pre-interpolative classification (docs/MODEL.md §3): every voxel's
//! windowed scalar through the transfer table, premultiplied `(a r, a g, a b, a)`, in an RGBA
//! 3D image (RGBA16F, 8 bytes a voxel, or RGBA8, 4) that the renderers interpolate instead
//! of classifying after interpolation. A compute shader makes it on the GPU, and again
//! whenever the transfer function or the voxels change.

use ash::vk;

use super::texture::TransferTexture;
use super::ParamsPush;
use crate::error::Result;
use crate::model::ClassifiedFormat;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::interface::push_bytes;
use crate::vulkan::voxel_pass::{VoxelPass, VoxelPassDesc};
use crate::vulkan::Role;
use crate::vulkan::{Context, Image, ImageDesc, Sampler};

/// The classification shader; `#rgba8`, `#rgba16f` name its variants.
pub(super) const SHADER: &str = "classify/classify.comp#";

impl ClassifiedFormat {
    /// The image format.
    pub fn vk(self) -> vk::Format {
        match self {
            Self::Rgba16f => vk::Format::R16G16B16A16_SFLOAT,
            Self::Rgba8 => vk::Format::R8G8B8A8_UNORM,
        }
    }
}

/// A volume's voxels classified through a transfer table, and the compute pass that makes
/// them (kept, to reclassify).
pub struct ClassifiedVolume {
    pass: VoxelPass,
    push: ParamsPush,
    sampler: Sampler,
    dims: [u32; 3],
    format: ClassifiedFormat,
}

impl ClassifiedVolume {
    /// Classifies `volume` (with its window) through `transfer` into `format`, submitting
    /// and waiting.
    pub fn compute(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        format: ClassifiedFormat,
    ) -> Result<Self> {
        // Per texel of the image: a bricked volume's pool classifies brick by brick, halos
        // included, and is sampled through the same page table.
        let dims = volume.image_dims();
        let [t0, k] = volume.scalar_mapping();
        let push = ParamsPush {
            params: [t0, k, transfer.size() as f32, 0.0],
        };
        let shader = format!("{SHADER}{}", format.name());
        let pass = VoxelPass::new(
            ctx,
            &VoxelPassDesc {
                shader: &shader,
                local_size: [4, 4, 4],
                inputs: &[
                    (volume.image().view(), volume.sampler().raw()),
                    (transfer.image().view(), transfer.sampler().raw()),
                ],
                output: ImageDesc::new_3d(format.vk(), dims).role(Role::ClassifiedVolume),
                push_bytes: push_bytes::<ParamsPush>(),
                name: "classified volume",
            },
        )?;
        let classified = Self {
            pass,
            push,
            sampler: Sampler::linear_clamp(ctx, "classified volume sampler")?,
            dims,
            format,
        };
        // SAFETY: the volume and table are borrowed and everything else is ours until the
        // wait ends.
        unsafe { classified.pass.run(&classified.push)? };
        Ok(classified)
    }

    /// Records the classification into `cmd` (after the table's or the volume's update,
    /// before the frame's draws): earlier reads of the classified volume finish first, later
    /// ones wait for the new voxels.
    ///
    /// # Safety
    /// `cmd` is recording on this volume's device outside a rendering scope; the volume and
    /// table it was made from and this classified volume outlive the commands.
    pub unsafe fn cmd_reclassify(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe { self.pass.cmd_run(cmd, &self.push) };
    }

    /// Classifies again and waits (the headless path after a table update).
    ///
    /// # Safety
    /// The volume and table it was made from are alive, and no other thread submits to the
    /// context's queue meanwhile.
    pub unsafe fn reclassify(&self) -> Result<()> {
        // SAFETY: upheld by the caller.
        unsafe { self.pass.run(&self.push) }
    }

    pub fn image(&self) -> &Image {
        self.pass.image()
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    pub fn format(&self) -> ClassifiedFormat {
        self.format
    }

    /// Bytes of device memory the classified voxels take.
    pub fn gpu_bytes(&self) -> u64 {
        self.dims.iter().map(|&d| u64::from(d)).product::<u64>() * self.format.bytes()
    }
}

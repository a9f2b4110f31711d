//! The precomputed gradient volume: docs/MODEL.md §5's central-difference gradient of the windowed
//! scalar per voxel (xyz) and the scalar (w), in RGBA16F (8 bytes a voxel), computed by a
//! compute shader on upload. Shading then costs one filtered fetch per sample instead of six.

use ash::vk;

use super::texture::VolumeTexture;
use crate::error::Result;
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::voxel_pass::{VoxelPass, VoxelPassDesc};
use crate::vulkan::Role;
use crate::vulkan::{Context, Image, ImageDesc, Sampler};

const FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;
const SHADER: &str = "gradient/gradient.comp";

gpu_block! {
    /// The push constants of `shaders/gradient/gradient.comp`.
    struct GradientPush {
        /// xy: the scalar mapping `[t0, k]`.
        mapping: [f32; 4],
        /// xyz: twice the spacing, relative to the largest.
        twice_spacing: [f32; 4],
    }
}

/// The gradient pass's interface, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    vec![VoxelPass::interface::<GradientPush>(SHADER, 1)]
}

/// Gradients of a volume on the GPU, and the compute pass that makes them (kept, so that they
/// can be recomputed when the voxels change).
pub struct GradientVolume {
    pass: VoxelPass,
    push: GradientPush,
    sampler: Sampler,
}

impl GradientVolume {
    /// Computes the gradients of `volume` (with its window).
    pub fn compute(ctx: &Context, volume: &VolumeTexture) -> Result<Self> {
        let [t0, k] = volume.scalar_mapping();
        // Spacing relative to the largest keeps the gradients' magnitude near that of voxel
        // differences (half floats overflow at 65504, e.g. for micrometre spacing in metres);
        // only their direction shades.
        let largest = volume
            .spacing()
            .into_iter()
            .fold(f64::MIN_POSITIVE, f64::max);
        let spacing = volume.spacing().map(|s| (2.0 * s / largest) as f32);
        let push = GradientPush {
            mapping: [t0, k, 0.0, 0.0],
            twice_spacing: [spacing[0], spacing[1], spacing[2], 0.0],
        };
        let pass = VoxelPass::new(
            ctx,
            &VoxelPassDesc {
                shader: SHADER,
                local_size: [4, 4, 4],
                inputs: &[(volume.image().view(), volume.sampler().raw())],
                output: ImageDesc::new_3d(FORMAT, volume.image_dims()).role(Role::GradientVolume),
                push_bytes: push_bytes::<GradientPush>(),
                name: "gradient volume",
            },
        )?;
        let gradients = Self {
            pass,
            push,
            sampler: Sampler::linear_clamp(ctx, "gradient sampler")?,
        };
        // SAFETY: the volume is borrowed and everything else is ours until the wait ends.
        unsafe { gradients.pass.run(&gradients.push)? };
        Ok(gradients)
    }

    /// Records the gradients' recomputation from the volume's voxels into `cmd` (after a
    /// [`VolumeTexture::cmd_update`], before the frame's draws): earlier reads of the
    /// gradients finish first, later ones wait for the new ones.
    ///
    /// # Safety
    /// `cmd` is recording on this volume's device outside a rendering scope; the volume it was
    /// computed from and this gradient volume outlive the commands.
    pub unsafe fn cmd_recompute(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe { self.pass.cmd_run(cmd, &self.push) };
    }

    pub fn image(&self) -> &Image {
        self.pass.image()
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// Bytes of device memory the gradients take.
    pub fn gpu_bytes(&self) -> u64 {
        let e = self.pass.image().extent();
        u64::from(e.width) * u64::from(e.height) * u64::from(e.depth) * 8
    }
}

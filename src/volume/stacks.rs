//! The three slice stacks of object-aligned 2D slicing (docs/MODEL.md §4): the volume (or, under
//! pre-interpolative classification, its classified voxels) copied into three 2D-array images,
//! one per principal axis, layer `l` of the stack across axis `a` being voxel slice `l` across
//! `a`. Sampling a layer is bilinear within that slice only. A compute shader transposes on the
//! GPU, once on creation and again whenever the source changes; the three copies cost three
//! times the source's memory ([`SliceStacks::gpu_bytes`]).

use ash::vk;

use crate::error::{Error, Result};
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::voxel_pass::{VoxelPass, VoxelPassDesc};
use crate::vulkan::Role;
use crate::vulkan::{Context, Image, ImageDesc, Sampler};

gpu_block! {
    /// The push constants of `shaders/stacks/stack.comp`.
    struct StackPush {
        /// 0, 1, 2: the stack across x, y, z.
        axis: u32,
    }
}

/// The stack passes' interface (every format's variant), for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    vec![VoxelPass::interface::<StackPush>("stacks/stack.comp#", 1)]
}

/// The stack format and shader variant of a source format: the same texels where the device
/// can store them, else 32-bit float (which holds every 8- and 16-bit UNORM value).
fn stack_format(ctx: &Context, source: vk::Format) -> Result<(vk::Format, &'static str)> {
    let same = match source {
        vk::Format::R8_UNORM => (source, "r8"),
        vk::Format::R16_UNORM => (source, "r16"),
        vk::Format::R32_SFLOAT => (source, "r32f"),
        vk::Format::R16G16B16A16_SFLOAT => (source, "rgba16f"),
        vk::Format::R8G8B8A8_UNORM => (source, "rgba8"),
        other => {
            return Err(Error::invalid(format!(
                "no slice stack holds texels of format {other:?}"
            )))
        }
    };
    let needed =
        vk::FormatFeatureFlags::STORAGE_IMAGE | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR;
    let single_channel = matches!(source, vk::Format::R8_UNORM | vk::Format::R16_UNORM);
    Ok(
        if single_channel && !ctx.format_features(same.0).contains(needed) {
            (vk::Format::R32_SFLOAT, "r32f")
        } else {
            same
        },
    )
}

/// The size of the stack across `axis` of a `dims` volume: (width, height) of its layers (the
/// other two axes, in order) and its layer count.
pub fn stack_shape(dims: [u32; 3], axis: usize) -> ([u32; 2], u32) {
    match axis {
        0 => ([dims[1], dims[2]], dims[0]),
        1 => ([dims[0], dims[2]], dims[1]),
        _ => ([dims[0], dims[1]], dims[2]),
    }
}

/// The three stacks and the passes that fill them (kept, to refill them).
pub struct SliceStacks {
    ctx: Context,
    passes: [VoxelPass; 3],
    sampler: Sampler,
    bytes: u64,
}

impl SliceStacks {
    /// Copies the `dims` 3D image `source` (sampled through `sampler`) into three stacks,
    /// submitting and waiting. Refused where a stack would exceed the device's 2D image size
    /// or array layers.
    pub fn build(
        ctx: &Context,
        (source, sampler): (&Image, vk::Sampler),
        dims: [u32; 3],
    ) -> Result<Self> {
        let (format, variant) = stack_format(ctx, source.format())?;
        let limits = ctx.limits();
        let shader = format!("stacks/stack.comp#{variant}");
        let mut bytes = 0;
        let passes = [0usize, 1, 2].map(|axis| {
            let ([width, height], layers) = stack_shape(dims, axis);
            if width.max(height) > limits.max_image_dimension2_d
                || layers > limits.max_image_array_layers
            {
                return Err(Error::invalid(format!(
                    "a {dims:?} volume needs slice stacks of {width}x{height} with {layers} layers; the device allows {}x{} with {} (use slice3d or a ray caster)",
                    limits.max_image_dimension2_d,
                    limits.max_image_dimension2_d,
                    limits.max_image_array_layers
                )));
            }
            let output =
                ImageDesc::new_2d_array(format, [width, height], layers).role(Role::SliceStacks);
            bytes += texel_bytes(format) * u64::from(width) * u64::from(height) * u64::from(layers);
            VoxelPass::new(
                ctx,
                &VoxelPassDesc {
                    shader: &shader,
                    local_size: [8, 8, 1],
                    inputs: &[(source.view(), sampler)],
                    output,
                    push_bytes: push_bytes::<StackPush>(),
                    name: ["slice stack x", "slice stack y", "slice stack z"][axis],
                },
            )
        });
        let [x, y, z] = passes;
        let stacks = Self {
            ctx: ctx.clone(),
            passes: [x?, y?, z?],
            sampler: Sampler::linear_clamp(ctx, "slice stack sampler")?,
            bytes,
        };
        // SAFETY: the source is borrowed and the stacks are ours.
        unsafe { stacks.rebuild()? };
        Ok(stacks)
    }

    /// [`Self::cmd_rebuild`], submitted to the context's queue and waited for.
    ///
    /// # Safety
    /// The source is alive, and no other thread submits to the queue meanwhile.
    pub unsafe fn rebuild(&self) -> Result<()> {
        self.ctx.submit_and_wait(|cmd| {
            // SAFETY: upheld by the caller; the wait ends before anything is freed.
            unsafe { self.cmd_rebuild(cmd) };
            Ok(())
        })
    }

    /// Records the copy of the source's texels into the three stacks (after the source
    /// changed, before the frame's draws): earlier reads of the stacks finish first, later
    /// ones wait for the new texels.
    ///
    /// # Safety
    /// `cmd` is recording on the stacks' device outside a rendering scope, after the commands
    /// that write the source; the source and the stacks outlive the commands.
    pub unsafe fn cmd_rebuild(&self, cmd: vk::CommandBuffer) {
        for (axis, pass) in (0u32..).zip(&self.passes) {
            // SAFETY: upheld by the caller.
            unsafe { pass.cmd_run(cmd, &StackPush { axis }) };
        }
    }

    /// The stack across `axis` (0, 1, 2 for x, y, z).
    pub fn stack(&self, axis: usize) -> &Image {
        self.passes[axis.min(2)].image()
    }

    /// The linear clamp-to-edge sampler the stacks are read with (bilinear within a layer).
    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// Bytes of device memory the three stacks take: three times the source's texels.
    pub fn gpu_bytes(&self) -> u64 {
        self.bytes
    }
}

/// Bytes of one texel of a stack format.
fn texel_bytes(format: vk::Format) -> u64 {
    match format {
        vk::Format::R8_UNORM => 1,
        vk::Format::R16_UNORM => 2,
        vk::Format::R16G16B16A16_SFLOAT => 8,
        _ => 4,
    }
}

#[cfg(test)]
mod tests {
    use super::stack_shape;

    #[test]
    fn each_stack_is_its_axis_slices_of_the_other_two_axes() {
        let dims = [3, 5, 7];
        assert_eq!(stack_shape(dims, 0), ([5, 7], 3));
        assert_eq!(stack_shape(dims, 1), ([3, 7], 5));
        assert_eq!(stack_shape(dims, 2), ([3, 5], 7));
    }
}

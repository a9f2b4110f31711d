//! A compute pass that writes every texel of an image it owns from the images it samples (the
//! gradient volume, the classified volume, the pre-integration table): one invocation per
//! texel, with the barriers that let it run inside a host's frame.

use ash::vk;

use super::barrier::cmd_image_barrier;
use super::descriptor::{BindingKind, DescriptorSet};
use super::interface::{Block, ShaderInterface};
use super::pipeline::Pipeline;
use super::{Access, Context, Image, ImageDesc};
use crate::error::{Error, Result};

/// What a voxel pass is.
#[derive(Clone, Copy, Debug)]
pub struct VoxelPassDesc<'a> {
    /// The compute shader and its workgroup size.
    pub shader: &'a str,
    pub local_size: [u32; 3],
    /// The images it samples, at bindings 0, 1, ..; the image it writes is the next binding.
    pub inputs: &'a [(vk::ImageView, vk::Sampler)],
    /// The image it writes (storage and sampled usage are added); its format must allow
    /// storage and linear filtering.
    pub output: ImageDesc,
    pub push_bytes: u32,
    /// What the image is, for its name and messages.
    pub name: &'static str,
}

/// The pipeline, its set, and the image it writes.
pub struct VoxelPass {
    ctx: Context,
    pipeline: Pipeline,
    set: DescriptorSet,
    image: Image,
    groups: [u32; 3],
}

impl VoxelPass {
    pub fn new(ctx: &Context, desc: &VoxelPassDesc<'_>) -> Result<Self> {
        let format = desc.output.format;
        let needed = vk::FormatFeatureFlags::STORAGE_IMAGE
            | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR;
        if !ctx.format_features(format).contains(needed) {
            return Err(Error::FormatUnsupported {
                format,
                feature: "storage and linear filtering (for a derived volume or table)",
            });
        }
        let image = Image::new(
            ctx,
            desc.output
                // Copied out by checks that read what the pass derived.
                .usage(
                    vk::ImageUsageFlags::STORAGE
                        | vk::ImageUsageFlags::SAMPLED
                        | vk::ImageUsageFlags::TRANSFER_SRC,
                ),
            desc.name,
        )?;
        let kinds = Self::bindings(desc.inputs.len());
        let set = DescriptorSet::new(ctx, &kinds, vk::ShaderStageFlags::COMPUTE, desc.name)?;
        for (binding, &(view, sampler)) in (0u32..).zip(desc.inputs) {
            set.write_image(
                binding,
                view,
                sampler,
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
        }
        let output_binding = u32::try_from(desc.inputs.len()).unwrap_or(u32::MAX);
        set.write_image(
            output_binding,
            image.view(),
            vk::Sampler::null(),
            vk::ImageLayout::GENERAL,
        );
        let pipeline = Pipeline::compute(ctx, desc.shader, &[set.layout()], desc.push_bytes)?;
        let e = desc.output.extent;
        // A 2D array's layers are its third dimension (one invocation per texel of each).
        let dims = [e.width, e.height, e.depth.max(desc.output.layers)];
        Ok(Self {
            ctx: ctx.clone(),
            pipeline,
            set,
            image,
            groups: std::array::from_fn(|i| dims[i].div_ceil(desc.local_size[i].max(1))),
        })
    }

    /// The set's bindings for `inputs` sampled images: those, then the storage image.
    pub fn bindings(inputs: usize) -> Vec<BindingKind> {
        let mut kinds = vec![BindingKind::Sampled; inputs];
        kinds.push(BindingKind::StorageImage);
        kinds
    }

    /// The interface of a pass running `shader` on `inputs` sampled images with push block
    /// `B`.
    pub fn interface<B: Block>(shader: impl Into<String>, inputs: usize) -> ShaderInterface {
        ShaderInterface::compute(shader, &Self::bindings(inputs)).push::<B>()
    }

    /// The image the pass writes.
    pub fn image(&self) -> &Image {
        &self.image
    }

    /// Records the pass with `push` into `cmd`: earlier reads of the image finish first, later
    /// sampling waits for the new texels.
    ///
    /// # Safety
    /// `cmd` is recording on this pass's device outside a rendering scope; the images the pass
    /// samples and the pass itself outlive the commands.
    pub unsafe fn cmd_run<B: Block>(&self, cmd: vk::CommandBuffer, push: &B) {
        let device = self.ctx.device();
        let [x, y, z] = self.groups;
        let image = self.image.raw();
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_image_barrier(
                device,
                cmd,
                image,
                (Access::Reused, Access::ComputeStorageWrite),
            );
            self.pipeline.bind(cmd, &[self.set.raw()]);
            self.pipeline.push_constants(cmd, push);
            device.cmd_dispatch(cmd, x, y, z);
            cmd_image_barrier(
                device,
                cmd,
                image,
                (Access::ComputeStorageWrite, Access::ShaderSampled),
            );
        }
    }

    /// Runs the pass with `push`, submitting to the context's queue and waiting.
    ///
    /// # Safety
    /// The images the pass samples are alive, and no other thread submits to the queue
    /// meanwhile.
    pub unsafe fn run<B: Block>(&self, push: &B) -> Result<()> {
        self.ctx.submit_and_wait(|cmd| {
            // SAFETY: upheld by the caller; the wait ends before anything is freed.
            unsafe { self.cmd_run(cmd, push) };
            Ok(())
        })
    }
}

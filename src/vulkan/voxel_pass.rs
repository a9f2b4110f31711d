//! A compute pass that writes every voxel of a 3D storage image from other bindings (the
//! gradient volume, the classified volume): one invocation per voxel in 4x4x4 workgroups, with
//! the barriers that let it run inside a host's frame.

use ash::vk;

use super::barrier::{cmd_image_barriers, image_barrier};
use super::descriptor::DescriptorSet;
use super::pipeline::Pipeline;
use super::{Access, Context, Image};
use crate::error::Result;

/// The pipeline, its set and push constants, and the image it writes.
pub struct VoxelPass {
    ctx: Context,
    pipeline: Pipeline,
    set: DescriptorSet,
    push: Vec<u8>,
    dims: [u32; 3],
}

impl VoxelPass {
    /// `shader` (4x4x4 workgroups) with `set` and `push` (the pipeline's push constants)
    /// writes an image of `dims` voxels.
    pub fn new(
        ctx: &Context,
        shader: &str,
        set: DescriptorSet,
        push: Vec<u8>,
        dims: [u32; 3],
    ) -> Result<Self> {
        let push_bytes = u32::try_from(push.len()).unwrap_or(u32::MAX);
        let pipeline = Pipeline::compute(ctx, shader, &[set.layout()], push_bytes)?;
        Ok(Self {
            ctx: ctx.clone(),
            pipeline,
            set,
            push,
            dims,
        })
    }

    /// Records the pass writing `image` into `cmd`: earlier reads of the image finish first,
    /// later sampling waits for the new voxels.
    ///
    /// # Safety
    /// `cmd` is recording on this pass's device outside a rendering scope; `image` is the one
    /// the set writes, and it and everything the set reads outlive the commands.
    pub unsafe fn cmd_run(&self, cmd: vk::CommandBuffer, image: &Image) {
        let device = self.ctx.device();
        let [x, y, z] = self.dims.map(|d| d.div_ceil(4));
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_image_barriers(
                device,
                cmd,
                &[image_barrier(
                    image.raw(),
                    Access::Reused,
                    Access::ComputeStorageWrite,
                )],
            );
            self.pipeline.bind(cmd, &[self.set.raw()]);
            self.pipeline.push_constants(cmd, &self.push);
            device.cmd_dispatch(cmd, x, y, z);
            cmd_image_barriers(
                device,
                cmd,
                &[image_barrier(
                    image.raw(),
                    Access::ComputeStorageWrite,
                    Access::ShaderSampled,
                )],
            );
        }
    }

    /// Runs the pass writing `image`, submitting to the context's queue and waiting.
    ///
    /// # Safety
    /// As [`Self::cmd_run`], and no other thread submits to the queue meanwhile.
    pub unsafe fn run(&self, image: &Image) -> Result<()> {
        self.ctx.submit_and_wait(|cmd| {
            // SAFETY: upheld by the caller; the wait ends before anything is freed.
            unsafe { self.cmd_run(cmd, image) };
            Ok(())
        })
    }
}

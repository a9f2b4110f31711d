//! Headless rendering: the library owns the target, records one frame, times it with
//! timestamp queries and reads the image back.

use ash::vk;

use super::slice3d::{FrameSettings, Slice3d, SlicePlan};
use crate::error::Result;
use crate::output::FloatImage;
use crate::target::RenderTarget;
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::query::TimestampQueries;
use crate::vulkan::{Access, Context};

/// An image rendered headless, with what it cost.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: FloatImage,
    /// GPU time of the frame's commands (timestamps), in milliseconds.
    pub gpu_ms: f64,
    pub plan: SlicePlan,
}

/// Renders one frame of `slicer` into `target` and reads it back.
pub fn render_slices(
    ctx: &Context,
    slicer: &mut Slice3d,
    target: &RenderTarget,
    settings: &FrameSettings,
) -> Result<Rendered> {
    let plan = slicer.prepare(settings)?;
    let timestamps = TimestampQueries::new(ctx, 2)?;
    let device = ctx.device();
    let image = target.image().raw();
    ctx.submit_and_wait(|cmd| {
        // SAFETY: `cmd` is recording; the target, slicer and its inputs outlive the wait.
        unsafe {
            timestamps.cmd_reset(cmd);
            cmd_image_barriers(
                device,
                cmd,
                &[image_barrier(
                    image,
                    Access::Nothing,
                    Access::ColorAttachment,
                )],
            );
            timestamps.cmd_write(cmd, 0, vk::PipelineStageFlags2::TOP_OF_PIPE);
            slicer.cmd_draw(cmd, target.image().view(), target.extent())?;
            timestamps.cmd_write(cmd, 1, vk::PipelineStageFlags2::BOTTOM_OF_PIPE);
        }
        Ok(())
    })?;
    let gpu_ms = timestamps
        .read_intervals_ms()?
        .first()
        .copied()
        .unwrap_or(0.0);
    let image = target.read_back(ctx, Access::ColorAttachment)?;
    Ok(Rendered {
        image,
        gpu_ms,
        plan,
    })
}

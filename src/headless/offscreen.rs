//! Headless rendering: the library owns the target, records one frame of any renderer, times
//! it with timestamp queries and reads the image back.

use ash::vk;

use crate::error::Result;
use crate::output::FloatImage;
use crate::render::renderer::{PassMarks, Renderer};
use crate::target::{RenderTarget, TargetView};
use crate::vulkan::barrier::cmd_image_barrier;
use crate::vulkan::query::{FragmentCounter, TimestampQueries};
use crate::vulkan::rendering::{cmd_begin_rendering_in, Load};
use crate::vulkan::{Access, Context};
use std::cell::RefCell;
use std::time::Instant;

/// Timestamps per frame: enough for the half-angle slicer's two passes per slice at 2000 slices.
const PASS_MARKS: u32 = 4096;

/// What one frame cost.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameTiming {
    /// GPU time of the frame's commands (timestamps), in milliseconds.
    pub gpu_ms: f64,
    /// From submission until the fence signalled: what a user waits for.
    pub wall_ms: f64,
    /// CPU time to record the command buffer, in microseconds.
    pub cpu_record_us: f64,
    /// Fragment-shader invocations (pipeline statistics), where the device counts them.
    pub fragments: Option<u64>,
    /// GPU milliseconds per pass name, in the order passes first ran; time after the last
    /// marked pass is `other`.
    pub passes: Vec<(&'static str, f64)>,
}

/// A frame rendered headless and what it cost on the GPU.
#[derive(Clone, Debug)]
pub struct Frame {
    pub image: FloatImage,
    /// GPU time of the frame's commands (timestamps), in milliseconds.
    pub gpu_ms: f64,
}

/// Renders frame 0 of `renderer`, prepared, over `target` cleared to `background` (alpha 0),
/// and reads it back: docs/MODEL.md §3's pixel `C + T background`, alpha `1 - T`.
///
/// # Safety
/// The textures `renderer` was made with (volume, transfer table) must still be alive, and
/// `target` must match the description the renderer was made for. A [`SceneRenderer`] (which
/// owns all of them) is the safe way to render.
///
/// [`SceneRenderer`]: super::scene_renderer::SceneRenderer
pub unsafe fn render_frame(
    ctx: &Context,
    renderer: &dyn Renderer,
    target: &RenderTarget,
    background: [f64; 3],
) -> Result<Frame> {
    let device = ctx.device();
    // SAFETY: forwarded from the caller.
    let timing = unsafe {
        time_frame(ctx, target, |cmd, view, marks| {
            cmd_clear_target(device, cmd, view, background);
            renderer.cmd_draw(cmd, 0, view, marks)
        })?
    };
    let image = target.read_back(ctx, Access::ColorAttachment)?;
    Ok(Frame {
        image,
        gpu_ms: timing.gpu_ms,
    })
}

/// Clears `target`'s region (in `COLOR_ATTACHMENT_OPTIMAL`) to `background` with alpha 0:
/// the host's scene where it has none but a background.
///
/// # Safety
/// `cmd` is recording outside a rendering scope.
pub unsafe fn cmd_clear_target(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    target: &TargetView,
    background: [f64; 3],
) {
    let [r, g, b] = background.map(|c| c as f32);
    // SAFETY: upheld by the caller.
    unsafe {
        cmd_begin_rendering_in(
            device,
            cmd,
            target.region(),
            &[(target.view, Load::Clear([r, g, b, 0.0]))],
            None,
        );
        device.cmd_end_rendering(cmd);
    }
}

/// Records one frame with `record` (which draws into the target it is given, in
/// `COLOR_ATTACHMENT_OPTIMAL`, ending its passes with the marks), submits it and measures it;
/// the image stays on the GPU (in `COLOR_ATTACHMENT_OPTIMAL`).
///
/// # Safety
/// What `record` records must be valid for `target` (its format and extent), and whatever it
/// samples must stay alive until this returns.
pub unsafe fn time_frame(
    ctx: &Context,
    target: &RenderTarget,
    record: impl FnOnce(vk::CommandBuffer, &TargetView, Option<&PassMarks>) -> Result<()>,
) -> Result<FrameTiming> {
    let timestamps = TimestampQueries::new(ctx, PASS_MARKS)?;
    let marks = PassMarks {
        queries: &timestamps,
        capacity: PASS_MARKS,
        names: RefCell::new(Vec::new()),
    };
    let fragments = FragmentCounter::new(ctx)?;
    let device = ctx.device();
    let image = target.image().raw();
    let mut cpu_record_us = 0.0;
    let mut submitted = Instant::now();
    ctx.submit_and_wait(|cmd| {
        let recording = Instant::now();
        // SAFETY: `cmd` is recording; the target and renderer outlive the wait.
        unsafe {
            timestamps.cmd_reset(cmd);
            if let Some(counter) = &fragments {
                counter.cmd_reset(cmd);
            }
            cmd_image_barrier(
                device,
                cmd,
                image,
                (Access::Reused, Access::ColorAttachment),
            );
            timestamps.cmd_write(cmd, 0, vk::PipelineStageFlags2::TOP_OF_PIPE);
            if let Some(counter) = &fragments {
                counter.cmd_begin(cmd);
            }
            record(cmd, &target.view(), Some(&marks))?;
            if let Some(counter) = &fragments {
                counter.cmd_end(cmd);
            }
            let end = marks.names.borrow().len() as u32 + 1;
            timestamps.cmd_write(cmd, end, vk::PipelineStageFlags2::BOTTOM_OF_PIPE);
        }
        cpu_record_us = recording.elapsed().as_secs_f64() * 1e6;
        submitted = Instant::now();
        Ok(())
    })?;
    let wall_ms = submitted.elapsed().as_secs_f64() * 1e3;
    let names = marks.names.into_inner();
    let intervals = timestamps.read_intervals_ms(names.len() as u32 + 2)?;
    let gpu_ms = intervals.iter().sum();
    let mut passes: Vec<(&'static str, f64)> = Vec::new();
    for (i, ms) in intervals.iter().enumerate() {
        let name = names.get(i).copied().unwrap_or("other");
        match passes.iter_mut().find(|(n, _)| *n == name) {
            Some((_, total)) => *total += ms,
            None => passes.push((name, *ms)),
        }
    }
    passes.retain(|(name, ms)| *name != "other" || *ms > 0.0);
    let fragments = fragments.map(|f| f.read()).transpose()?;
    Ok(FrameTiming {
        gpu_ms,
        wall_ms,
        cpu_record_us,
        fragments,
        passes,
    })
}

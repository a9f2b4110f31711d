//! The one contract every GPU method implements: plan a frame on the CPU ([`Renderer::prepare`]),
//! then record it into a command buffer the caller owns ([`Renderer::cmd_draw`]).
//!
//! Each method's constructor takes what it is built for (volume and transfer textures,
//! compositing, target format, shading, ...), and builds only that. After construction
//! the scene renderer, the benchmarks and an embedding host drive every method alike, through
//! a `Box<dyn Renderer>`.

use ash::vk;

use super::offscreen::PassMarks;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::model::{Method, Sampling};
use crate::target::TargetFormat;

/// What one frame looks like: the view, how densely to sample it, and the ray casters' options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSettings {
    pub camera: Camera,
    /// Plane spacing for slicers, segment length for ray casters (`Slices(n)`: the box's
    /// diagonal over `n`).
    pub sampling: Sampling,
    pub background: [f64; 3],
    /// Opacity at which ray casters stop a ray; 1 turns termination off. Slicers ignore it.
    pub early_termination: f64,
    /// Seed of jittered ray starts (ray casters); `None`: no jitter.
    pub jitter_seed: Option<u32>,
}

impl FrameSettings {
    /// `camera` sampled as `sampling` over a black background, with no early termination and
    /// no jitter: the exact settings, which fields can then trade for speed.
    pub fn new(camera: Camera, sampling: Sampling) -> Self {
        Self {
            camera,
            sampling,
            background: [0.0; 3],
            early_termination: 1.0,
            jitter_seed: None,
        }
    }

    /// The ray casters' segment length for a box of half-extent `half`, checked.
    pub(crate) fn ray_step(&self, half: glam::DVec3) -> Result<f64> {
        let step = self.sampling.step(half);
        if step.is_finite() && step > 0.0 {
            Ok(step)
        } else {
            Err(Error::invalid(format!(
                "ray step {step} must be positive and finite"
            )))
        }
    }
}

/// What [`Renderer::prepare`] planned for a frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FramePlan {
    /// Slices the frame draws (slicers).
    pub slices: Option<u32>,
    /// Marching passes the frame records (the multi-pass ray caster).
    pub passes: Option<u32>,
}

/// The colour image a frame is recorded into: an image of the renderer's format, `extent`
/// pixels, with `view` a 2-D colour view of its first mip level and layer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetView {
    pub image: vk::Image,
    pub view: vk::ImageView,
    pub extent: vk::Extent2D,
}

/// A GPU rendering method, ready to record frames.
///
/// Renderers are `Send`: one may be built on one thread and recorded on another. They are not
/// `Sync`, as `prepare` writes the uniforms `cmd_draw` reads.
pub trait Renderer: Send {
    /// The method this renderer implements.
    fn method(&self) -> Method;

    /// The colour format of the target it records into.
    fn format(&self) -> TargetFormat;

    /// Plans the frame and writes its uniforms. Call before [`Self::cmd_draw`], while no
    /// earlier frame of this renderer is pending on the GPU.
    fn prepare(&mut self, frame: &FrameSettings) -> Result<FramePlan>;

    /// Records the prepared frame into `cmd`, drawing into `target`, which must be in
    /// `COLOR_ATTACHMENT_OPTIMAL` (left so), have this renderer's format and the extent the
    /// renderer and the prepared camera were made for. Passes end with `marks`, when given.
    ///
    /// # Safety
    /// `cmd` must be recording on this renderer's device, outside a rendering scope; the
    /// volume and transfer table the renderer was made with must still be alive and in
    /// `ShaderSampled`; `target` must stay alive until the commands complete.
    unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()>;

    /// Recomputes what depends on the transfer function (such as empty-space flags) after the
    /// table this renderer was made with was updated.
    fn transfer_changed(&mut self) -> Result<()> {
        Ok(())
    }
}

//! The one contract every GPU method implements: plan a frame on the CPU ([`Renderer::prepare`]),
//! then record it into a command buffer the caller owns ([`Renderer::cmd_draw`]).
//!
//! Each method's constructor takes what it is built for (volume and transfer textures,
//! compositing, target format, shading, ...), and builds only that. After construction
//! the scene renderer, the benchmarks and an embedding host drive every method alike, through
//! a `Box<dyn Renderer>`.

use ash::vk;

use super::offscreen::PassMarks;
use crate::camera::{box_corners, Camera};
use crate::error::{Error, Result};
use crate::model::{Method, Sampling};
use crate::view::{View, ViewRays};
use crate::vulkan::Context;

/// What a renderer draws into, described once when it is made, as a host engine describes its
/// frame to Dear ImGui's Vulkan backend (`ImGui_ImplVulkan_InitInfo`) or egui-ash-renderer:
/// every frame's [`TargetView`] must match it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetDesc {
    /// The colour image's format: any the device can blend into (`COLOR_ATTACHMENT_BLEND`),
    /// sRGB and BGRA included. The volume is composited over what the image already holds.
    pub color_format: vk::Format,
    /// The format of the host's depth image, when the volume meets the host's opaque scene
    /// (docs/MODEL.md §9); `None`: no depth input. The image needs `SAMPLED` usage.
    pub depth_format: Option<vk::Format>,
    /// Samples per pixel of the colour image: only `TYPE_1` for now.
    pub samples: vk::SampleCountFlags,
    /// The images' size; a renderer's intermediate images have this size.
    pub extent: vk::Extent2D,
    /// How many frames the host records before waiting for the oldest (its frames in
    /// flight): per-frame uniforms and descriptor sets form a ring of this many.
    pub frames_in_flight: u32,
}

impl TargetDesc {
    /// An offscreen target of `format`, `width x height`, one frame in flight, no depth.
    pub fn offscreen(format: vk::Format, width: u32, height: u32) -> Self {
        Self {
            color_format: format,
            depth_format: None,
            samples: vk::SampleCountFlags::TYPE_1,
            extent: vk::Extent2D { width, height },
            frames_in_flight: 1,
        }
    }

    /// The `depth` vector of the uniform blocks: 1 if the host's depth is bound, and one over
    /// the target's size.
    pub(crate) fn depth_uniform(&self) -> [f32; 4] {
        [
            if self.depth_format.is_some() {
                1.0
            } else {
                0.0
            },
            1.0 / self.extent.width as f32,
            1.0 / self.extent.height as f32,
            0.0,
        ]
    }

    /// Checks the description against the device: the colour format blends, the depth format
    /// can be sampled, one sample, a size within the framebuffer limits, frames in flight.
    pub fn validate(&self, ctx: &Context) -> Result<()> {
        let limits = ctx.limits();
        let vk::Extent2D { width, height } = self.extent;
        if width == 0
            || height == 0
            || width > limits.max_framebuffer_width
            || height > limits.max_framebuffer_height
        {
            return Err(Error::DeviceLimit {
                what: format!("a {width}x{height} target"),
                reason: format!(
                    "sizes must lie in 1..={} x 1..={}",
                    limits.max_framebuffer_width, limits.max_framebuffer_height
                ),
            });
        }
        if self.samples != vk::SampleCountFlags::TYPE_1 {
            return Err(Error::invalid(format!(
                "the target has {:?} samples per pixel; only one is supported",
                self.samples
            )));
        }
        if !(1..=16).contains(&self.frames_in_flight) {
            return Err(Error::invalid(format!(
                "frames in flight must lie in 1..=16, got {}",
                self.frames_in_flight
            )));
        }
        if !ctx
            .format_features(self.color_format)
            .contains(vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND)
        {
            return Err(Error::FormatUnsupported {
                format: self.color_format,
                feature: "blending as the colour target",
            });
        }
        if let Some(depth) = self.depth_format {
            if !ctx
                .format_features(depth)
                .contains(vk::FormatFeatureFlags::SAMPLED_IMAGE)
            {
                return Err(Error::FormatUnsupported {
                    format: depth,
                    feature: "sampling the host's depth",
                });
            }
        }
        Ok(())
    }
}

/// The host's depth image for one frame: a view of its depth aspect, the colour's extent, in
/// `layout` (`DEPTH_STENCIL_READ_ONLY_OPTIMAL`, or `DEPTH_READ_ONLY_OPTIMAL`,
/// `READ_ONLY_OPTIMAL`, `GENERAL`), its writes made visible to fragment-shader sampled reads,
/// as the host's projection wrote it (reversed-Z and an infinite far plane included).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DepthView {
    pub view: vk::ImageView,
    pub layout: vk::ImageLayout,
}

/// The colour image a frame is recorded into, and the host's depth for it. The colour image
/// is in `COLOR_ATTACHMENT_OPTIMAL` on entry and is left so.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetView {
    pub image: vk::Image,
    /// A 2-D colour view of its first mip level and layer.
    pub view: vk::ImageView,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    /// The host's depth; required when the description has a depth format.
    pub depth: Option<DepthView>,
}

impl TargetView {
    /// Refuses a target that differs from the description the renderer was made for.
    pub fn check(&self, desc: &TargetDesc) -> Result<()> {
        if self.format != desc.color_format || self.extent != desc.extent {
            return Err(Error::invalid(format!(
                "the target is {:?} {}x{}, the renderer was made for {:?} {}x{}",
                self.format,
                self.extent.width,
                self.extent.height,
                desc.color_format,
                desc.extent.width,
                desc.extent.height
            )));
        }
        if self.depth.is_some() != desc.depth_format.is_some() {
            return Err(Error::invalid(
                "the target's depth must be given exactly when the description has a depth format",
            ));
        }
        let readable = [
            vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
            vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
            vk::ImageLayout::READ_ONLY_OPTIMAL,
            vk::ImageLayout::GENERAL,
        ];
        if let Some(depth) = self.depth.filter(|d| !readable.contains(&d.layout)) {
            return Err(Error::invalid(format!(
                "the host's depth is in {:?}; the renderers sample it in a read-only depth layout ({readable:?})",
                depth.layout
            )));
        }
        Ok(())
    }
}

/// What one frame looks like: the view, how densely to sample it, and the ray casters' options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSettings {
    /// The host's matrices (a scene camera's with [`FrameSettings::new`]).
    pub view: View,
    /// Plane spacing for slicers, segment length for ray casters (`Slices(n)`: the box's
    /// diagonal over `n`).
    pub sampling: Sampling,
    /// Opacity at which ray casters stop a ray; 1 turns termination off. Slicers ignore it.
    pub early_termination: f64,
    /// Seed of jittered ray starts (ray casters); `None`: no jitter.
    pub jitter_seed: Option<u32>,
}

impl FrameSettings {
    /// `camera`'s view sampled as `sampling`, with no early termination and no jitter: the
    /// exact settings, which fields can then trade for speed.
    pub fn new(camera: &Camera, sampling: Sampling) -> Self {
        Self {
            view: View::of_camera(camera, camera_reach(camera)),
            sampling,
            early_termination: 1.0,
            jitter_seed: None,
        }
    }

    /// The box-space rays of the view for `extent`.
    pub(crate) fn rays(&self, extent: vk::Extent2D) -> Result<ViewRays> {
        self.view.rays(extent.width, extent.height)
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

/// How far ahead an orthographic camera's depth range reaches: past the farthest corner of the
/// largest box (`[-1/2, 1/2]^3`) and a margin as deep again for opaque geometry around it.
pub fn camera_reach(camera: &Camera) -> f64 {
    let forward = camera.frame().forward;
    let farthest = box_corners(glam::DVec3::splat(0.5))
        .iter()
        .map(|c| (*c - camera.eye).dot(forward))
        .fold(0.0f64, f64::max);
    2.0 * farthest + 2.0
}
/// What each frame in flight's `prepare` planned, for its `cmd_draw` to find.
pub(crate) struct FramePlans<P> {
    plans: Vec<Option<P>>,
    renderer: &'static str,
}

impl<P: Copy> FramePlans<P> {
    /// One empty slot per frame in flight of `target`, for the renderer named `renderer`.
    pub(crate) fn new(target: &TargetDesc, renderer: &'static str) -> Self {
        Self {
            plans: vec![None; target.frames_in_flight as usize],
            renderer,
        }
    }

    pub(crate) fn set(&mut self, frame: usize, plan: P) -> Result<()> {
        let frames = self.plans.len();
        let slot = self.plans.get_mut(frame).ok_or_else(|| {
            Error::invalid(format!(
                "frame index {frame} is not below the {frames} frames in flight"
            ))
        })?;
        *slot = Some(plan);
        Ok(())
    }

    pub(crate) fn get(&self, frame: usize) -> Option<P> {
        self.plans.get(frame).copied().flatten()
    }

    /// Frame `frame`'s plan, or the error of recording a frame that was not prepared.
    pub(crate) fn prepared(&self, frame: usize) -> Result<P> {
        self.get(frame).ok_or_else(|| {
            Error::invalid(format!(
                "{}::prepare was not called for frame {frame}",
                self.renderer
            ))
        })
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

/// A GPU rendering method, ready to record frames.
///
/// Renderers are `Send`: one may be built on one thread and recorded on another. They are not
/// `Sync`, as `prepare` writes the uniforms `cmd_draw` reads.
pub trait Renderer: Send {
    /// The method this renderer implements.
    fn method(&self) -> Method;

    /// The target it was made for.
    fn target(&self) -> &TargetDesc;

    /// Plans frame `frame_index` (below the description's frames in flight) and writes its
    /// uniforms. The host must have waited for the previous frame of that index to complete.
    fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan>;

    /// Records prepared frame `frame_index` into `cmd`: the volume composited, premultiplied
    /// over, onto what `target` holds (x-ray: multiplied by the transmittance), stopping at the
    /// host's depth. One `cmd_draw` per frame index per submission. Passes end with `marks`,
    /// when given. docs/EMBEDDING.md states what is expected on entry and left on exit.
    ///
    /// # Safety
    /// - `cmd` is recording on this renderer's device, outside a rendering scope, and is
    ///   submitted to the context's queue (the renderer's own images are ordered between frames
    ///   by barriers on that one queue).
    /// - The previous submission that used `frame_index` has completed (this frame's
    ///   descriptor set is rewritten).
    /// - Command buffers holding this renderer's frames are submitted in the order they were
    ///   recorded, none left unsubmitted: a renderer records the rebuild of a table it derives
    ///   (the ray caster's step table) into the first frame that needs it.
    /// - The volume and transfer table the renderer was made with are in `ShaderSampled` and
    ///   stay alive until the commands complete; so do `target`'s images, which are in the
    ///   states [`TargetView`] and [`DepthView`] say, the depth image of the colour's extent.
    unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()>;

    /// Recomputes what depends on the transfer function (such as empty-space flags) after the
    /// table this renderer was made with was updated, submitting to the context's queue and
    /// waiting (the headless path).
    ///
    /// # Safety
    /// The volume and transfer table the renderer was made with must still be alive (the
    /// renderer reads their views), and no other thread may submit to the context's queue
    /// meanwhile.
    unsafe fn transfer_changed(&mut self) -> Result<()> {
        Ok(())
    }

    /// Records that recomputation into `cmd`, a host's frame, after the table's
    /// [`crate::transfer::texture::TransferTexture::cmd_update`] and before this frame's
    /// [`Self::cmd_draw`].
    ///
    /// # Safety
    /// As [`Self::cmd_draw`]'s first and third points: `cmd` records outside a rendering scope
    /// for the context's queue, and the renderer's textures outlive the commands.
    unsafe fn cmd_transfer_changed(&self, cmd: vk::CommandBuffer) {
        let _ = cmd;
    }

    /// Records the recomputation of what the renderer derived from the voxels (precomputed
    /// gradients, the empty-space grid) into `cmd`, a host's frame, after the volume's
    /// [`crate::volume::texture::VolumeTexture::cmd_update`] and before this frame's
    /// [`Self::cmd_draw`].
    ///
    /// # Safety
    /// As [`Self::cmd_transfer_changed`].
    unsafe fn cmd_volume_changed(&self, cmd: vk::CommandBuffer);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_send<T: Send>() {}

    /// Renderers may be built on one thread and recorded on another.
    #[test]
    fn renderers_are_send() {
        is_send::<crate::render::slicing::Slice3d>();
        is_send::<crate::render::slicing::Slice2d>();
        is_send::<crate::render::slicing::HalfAngle>();
        is_send::<crate::render::raycast::Raycaster>();
        is_send::<crate::render::raycast::MultipassRaycaster>();
        is_send::<Box<dyn Renderer>>();
    }
}

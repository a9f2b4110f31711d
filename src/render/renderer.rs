//! The one contract every GPU method implements: plan a frame on the CPU ([`Renderer::prepare`]),
//! then record it into a command buffer the caller owns ([`Renderer::cmd_draw`]).
//!
//! Each method's constructor takes what it is built for (volume and transfer textures,
//! compositing, target format, shading, ...), and builds only that. After construction
//! the scene renderer, the benchmarks and an embedding host drive every method alike, through
//! a `Box<dyn Renderer>`.

use std::cell::RefCell;

use ash::vk;

use crate::camera::{box_corners, Camera};
use crate::error::{Error, Result};
use crate::model::{Method, Sampling};
// What a renderer draws into, defined with the targets; here too, where methods and hosts look.
use crate::render::composite::cmd_begin_onto_target;
pub use crate::target::{DepthView, HostScope, TargetDesc, TargetView};
use crate::view::{View, ViewRays};
use crate::vulkan::query::TimestampQueries;

/// Timestamps a renderer writes at the end of each of its passes, so a frame's GPU time splits
/// by pass. Passes of the same name (the half-angle slicer's eye and light passes, one per
/// slice) add up.
pub struct PassMarks<'a> {
    pub(crate) queries: &'a TimestampQueries,
    pub(crate) capacity: u32,
    pub(crate) names: RefCell<Vec<&'static str>>,
}

impl PassMarks<'_> {
    /// Marks the end of pass `name`: the GPU time since the previous mark (or the frame's
    /// start) is charged to it. Marks beyond the pool's capacity are dropped (their time goes
    /// to the next mark that fits, or to `other`).
    ///
    /// # Safety
    /// `cmd` must be recording the frame these marks were made for, outside a rendering scope.
    pub unsafe fn end_pass(&self, cmd: vk::CommandBuffer, name: &'static str) {
        let mut names = self.names.borrow_mut();
        // Index 0 is the frame's start; the last index is kept for its end.
        let index = names.len() as u32 + 1;
        if index + 1 < self.capacity {
            // SAFETY: upheld by the caller; the index is within the pool.
            unsafe {
                self.queries
                    .cmd_write(cmd, index, vk::PipelineStageFlags2::ALL_COMMANDS)
            };
            names.push(name);
        }
    }
}

/// Marks `name`'s end if marks are being taken.
///
/// # Safety
/// As [`PassMarks::end_pass`].
pub unsafe fn end_pass(marks: Option<&PassMarks>, cmd: vk::CommandBuffer, name: &'static str) {
    if let Some(marks) = marks {
        // SAFETY: forwarded from the caller.
        unsafe { marks.end_pass(cmd, name) };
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

/// Which part of a frame [`Renderer::cmd_record`] records ([`Renderer::cmd_draw`],
/// [`Renderer::cmd_draw_before_scope`], [`Renderer::cmd_draw_in_scope`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Recording {
    /// All of it, in scopes of its own.
    Whole,
    /// Everything but the last pass onto the target, before the host's scope.
    BeforeScope,
    /// The last pass, in the host's scope.
    InScope,
}

impl Recording {
    /// Whether this part holds the work before the last pass.
    pub fn before_last_pass(self) -> bool {
        self != Self::InScope
    }

    /// Records the last pass onto `target`, `draw`, when this part holds it: in a scope of
    /// its own over the target's region for [`Self::Whole`] (ended with the mark `name`), in
    /// the host's for [`Self::InScope`].
    ///
    /// # Safety
    /// As the [`Renderer`] method this part stands for; `draw` records draws valid there.
    pub(crate) unsafe fn cmd_last_pass(
        self,
        device: &ash::Device,
        cmd: vk::CommandBuffer,
        target: &TargetView,
        (marks, name): (Option<&PassMarks>, &'static str),
        draw: impl FnOnce(),
    ) {
        // SAFETY: upheld by the caller.
        unsafe {
            match self {
                Self::Whole => {
                    cmd_begin_onto_target(device, cmd, target);
                    draw();
                    device.cmd_end_rendering(cmd);
                    end_pass(marks, cmd, name);
                }
                Self::InScope => draw(),
                Self::BeforeScope => {}
            }
        }
    }
}

/// What each frame in flight's `prepare` planned, for its `cmd_draw` to find.
pub(crate) struct FramePlans<P> {
    plans: Vec<Option<P>>,
    renderer: &'static str,
    /// Per frame index, the region whose work before the host's scope is recorded and whose
    /// last pass is not yet: the last pass must be recorded for the same region.
    staged: RefCell<Vec<Option<vk::Rect2D>>>,
}

impl<P: Copy> FramePlans<P> {
    /// One empty slot per frame in flight of `target`, for the renderer named `renderer`.
    pub(crate) fn new(target: &TargetDesc, renderer: &'static str) -> Self {
        let frames = target.frames_in_flight as usize;
        Self {
            plans: vec![None; frames],
            renderer,
            staged: RefCell::new(vec![None; frames]),
        }
    }

    /// Frame `frame`'s plan for `recording`'s part of it into `target`, refused before anything
    /// is recorded: a target unlike the description `desc`, a frame not prepared, `cmd_draw`
    /// for a renderer made for the host's scope or the scope's parts for one that is not, and
    /// a last pass without the work before the scope for that frame and region.
    pub(crate) fn for_recording(
        &self,
        frame: usize,
        (desc, target): (&TargetDesc, &TargetView),
        recording: Recording,
    ) -> Result<P> {
        let for_host_scope = desc.host_scope.is_some();
        if for_host_scope == (recording == Recording::Whole) {
            return Err(Error::invalid(if for_host_scope {
                format!(
                    "{} was made for the host's rendering scope (TargetDesc::host_scope): record it with cmd_draw_before_scope and cmd_draw_in_scope",
                    self.renderer
                )
            } else {
                format!(
                    "{} was made for scopes of its own (TargetDesc::host_scope is None): record it with cmd_draw",
                    self.renderer
                )
            }));
        }
        let plan = self.prepared(frame)?;
        let mut staged = self.staged.borrow_mut();
        let region = target.region();
        if recording == Recording::InScope {
            match staged[frame] {
                Some(before) if before == region => {}
                Some(before) => {
                    return Err(Error::invalid(format!(
                        "{}::cmd_draw_in_scope for frame {frame} is for the region {region:?}, cmd_draw_before_scope was for {before:?}",
                        self.renderer
                    )))
                }
                None => {
                    return Err(Error::invalid(format!(
                        "{}::cmd_draw_before_scope was not recorded for frame {frame} before cmd_draw_in_scope",
                        self.renderer
                    )))
                }
            }
        }
        target.check(desc)?;
        staged[frame] = match recording {
            Recording::BeforeScope => Some(region),
            Recording::Whole | Recording::InScope => None,
        };
        Ok(plan)
    }

    /// Forgets every frame's plan (a resize: frames are prepared again for the new extent).
    pub(crate) fn clear(&mut self) {
        self.plans.iter_mut().for_each(|plan| *plan = None);
        self.staged
            .get_mut()
            .iter_mut()
            .for_each(|region| *region = None);
    }

    pub(crate) fn set(&mut self, frame: usize, plan: P) -> Result<()> {
        let frames = self.plans.len();
        let slot = self.plans.get_mut(frame).ok_or_else(|| {
            Error::invalid(format!(
                "frame index {frame} is not below the {frames} frames in flight"
            ))
        })?;
        *slot = Some(plan);
        self.staged.get_mut()[frame] = None;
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
    /// uniforms. It also declares the slot's previous frame complete to the context, which
    /// then destroys what was dropped while that frame was in flight (`vulkan::retire`).
    ///
    /// # Safety
    /// Every command buffer recorded with frame index `frame_index` before this call (by any
    /// renderer or texture of this context) has been submitted, and its execution has
    /// completed: the host waited for that frame's fence.
    unsafe fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan>;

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
    ) -> Result<()> {
        // SAFETY: forwarded from the caller.
        unsafe { self.cmd_record(cmd, frame_index, (target, marks), Recording::Whole) }
    }

    /// For a renderer made for the host's rendering scope ([`TargetDesc::host_scope`]):
    /// records into `cmd`, outside any rendering scope and before the host begins the one it
    /// records the volume in, the work Vulkan forbids inside one: the recomputation of what
    /// follows a replaced table, the ray caster's step table, and every pass but the last into
    /// the renderer's own images (accumulation, extremum, eye and light buffers, the
    /// multi-pass caster's marching). The host's depth must be complete and in its read-only
    /// layout from here to the end of its scope. Passes end with `marks`, when given.
    ///
    /// # Safety
    /// As [`Self::cmd_draw`]; the host then begins a scope with `target` as its colour
    /// attachment (and the description's scope attachments) and records
    /// [`Self::cmd_draw_in_scope`] for the same frame into it, in the same command buffer.
    unsafe fn cmd_draw_before_scope(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()> {
        let recording = Recording::BeforeScope;
        // SAFETY: forwarded from the caller.
        unsafe { self.cmd_record(cmd, frame_index, (target, marks), recording) }
    }

    /// Records frame `frame_index`'s last pass onto `target` into the rendering scope the host
    /// has begun in `cmd` (after [`Self::cmd_draw_before_scope`]): the volume blended onto the
    /// target's region, or the composite of what the renderer accumulated. It sets the
    /// viewport and scissor to the region and binds its own pipeline and descriptor set: the
    /// host rebinds its pipeline, sets, push constants, viewport and scissor before drawing
    /// again in the scope.
    ///
    /// # Safety
    /// As [`Self::cmd_draw`], but inside a rendering scope the host began on `target`'s colour
    /// view, compatible with the description (its samples, [`TargetDesc::host_scope`]'s
    /// attachment formats), whose depth and stencil attachments, if any, are in read-only
    /// layouts.
    unsafe fn cmd_draw_in_scope(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: &TargetView,
    ) -> Result<()> {
        // SAFETY: forwarded from the caller.
        unsafe { self.cmd_record(cmd, frame_index, (target, None), Recording::InScope) }
    }

    /// Records `recording`'s part of prepared frame `frame_index`: what the three methods
    /// above record, the one a method implements.
    ///
    /// # Safety
    /// As the method `recording` stands for.
    unsafe fn cmd_record(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: (&TargetView, Option<&PassMarks>),
        recording: Recording,
    ) -> Result<()>;

    /// Makes the renderer draw into a target of `extent` from its next `prepare` on: its
    /// intermediate images are replaced by ones of that size (the old ones destroyed once
    /// the frames that may use them complete), its pipelines kept. Frames recorded after this
    /// call must use the new extent.
    fn resize(&mut self, extent: vk::Extent2D) -> Result<()>;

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
    /// [`Self::cmd_draw`]. Not needed any more: `cmd_draw` notices a replaced table and
    /// records it first (once, whether or not this was called).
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

//! View-aligned 3D-texture slicing (`method = "slice3d"`).
//!
//! Planes perpendicular to the view direction, `step` apart (or `slices` across the box's depth
//! range), drawn in visibility order with one instanced draw: the vertex shader intersects each
//! plane with the box (`shaders/slicing/slice.vert`), so no slice geometry exists on the CPU.
//! The fragment shader classifies after interpolation and corrects opacity for the ray length
//! its sample stands for; fixed-function blending composites (`slicing/passes.rs`).
//!
//! Every slice fragment stops at the host's depth (docs/MODEL.md §9): a sample behind the
//! opaque surface is discarded, the one whose stretch the surface cuts is shortened.

use ash::vk;

use super::passes::{SliceShaders, SlicerCore, SlicerDesc};
use super::{
    refuse_oblique_rays, smallest_cosine_meeting_the_box, SliceOptions, SlicePlan, SliceView,
};
use crate::error::Result;
use crate::model::{Compositing, Method};
use crate::render::bindings::forward_derived_updates;
use crate::render::renderer::{
    FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::render::renderer::{PassMarks, Recording};
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::context::FrameSlots;
use crate::vulkan::Context;

/// The view-aligned slicer for one volume, transfer table, compositing mode and target.
pub struct Slice3d {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    /// Declares frames complete and notes those recorded (`vulkan::retire`).
    slots: FrameSlots,
    core: SlicerCore,
    plans: FramePlans<SlicePlan>,
}

impl Slice3d {
    /// Builds what `compositing` needs, and nothing else: an accumulation image only for
    /// `under` (or a target of another format than `framebuffer`), the intermediate and the
    /// resolve pass only for `mip` / `minip`.
    pub fn new(
        ctx: &Context,
        textures: (&VolumeTexture, &TransferTexture),
        options: SliceOptions,
        target: &TargetDesc,
    ) -> Result<Self> {
        let shaders = SliceShaders {
            vertex: "slicing/slice.vert#view",
            fragment_prefix: "",
        };
        Ok(Self {
            slots: FrameSlots::new(ctx),
            core: SlicerCore::new(
                ctx,
                textures,
                (&options, target),
                &SlicerDesc {
                    own: &[],
                    shaders,
                    name: "slice3d",
                },
            )?,
            plans: FramePlans::new(target, "Slice3d"),
        })
    }

    /// Frame `frame_index`'s slices, once prepared.
    pub fn plan(&self, frame_index: usize) -> Option<SlicePlan> {
        self.plans.get(frame_index)
    }

    /// The gradient volume, when shading uses precomputed gradients.
    pub fn gradients(&self) -> Option<&GradientVolume> {
        self.core.bindings.gradients.as_ref()
    }

    pub fn compositing(&self) -> Compositing {
        self.core.passes.compositing()
    }
}

impl Renderer for Slice3d {
    fn method(&self) -> Method {
        Method::Slice3d
    }

    fn target(&self) -> &TargetDesc {
        &self.core.target
    }

    forward_derived_updates!(core.bindings);

    /// Computes the frame's slice plan and writes its uniforms.
    unsafe fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan> {
        // SAFETY: the caller's promise: the slot's previous submission completed.
        unsafe { self.slots.completed(frame_index) };
        let view = SliceView::new(&frame.view, self.core.target.extent)?;
        let plan = SlicePlan::new(&view.rays, self.core.geometry.half_extent, frame.sampling)?;
        let axis = view.rays.axis();
        let oblique =
            smallest_cosine_meeting_the_box(&view.rays, self.core.geometry.half_extent, axis);
        refuse_oblique_rays(
            "slice3d",
            oblique,
            "the view direction",
            "use raycast, or narrow camera.fov_y",
        )?;
        let mut uniforms = self.core.uniforms(&view, (axis, plan), 0);
        // A ray whose stretch in the box lies between two planes (a thin box, an edge, a
        // corner) crosses neither inside it: the polygons are grown by half the planes'
        // spacing along the most oblique ray that can meet the box (at least MIN_COSINE, or
        // the view was refused), so that the plane nearest the stretch's middle reaches it
        // (shaders/slicing/slice.frag).
        uniforms.stack_layers[2] = (0.5 * plan.spacing / oblique) as f32;
        self.core
            .commit_frame((&mut self.plans, plan), frame_index, &uniforms, plan.count)
    }

    fn resize(&mut self, extent: vk::Extent2D) -> Result<()> {
        self.core.resize(extent)?;
        self.plans.clear();
        Ok(())
    }

    unsafe fn cmd_record(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        (target, marks): (&TargetView, Option<&PassMarks>),
        recording: Recording,
    ) -> Result<()> {
        let plan = self
            .plans
            .for_recording(frame_index, (&self.core.target, target), recording)?;
        // SAFETY: upheld by the caller.
        unsafe {
            self.core.cmd_record(
                cmd,
                (frame_index, plan.count, recording),
                (target, marks),
                (&self.slots, self),
                |_| Ok(()),
            )
        }
    }
}

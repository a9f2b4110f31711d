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

use super::passes::{SlicePasses, SliceShaders};
use super::{FrameUniforms, SlicePlan, SliceView};
use crate::error::Result;
use crate::model::{Compositing, Gradients, Method, ShadingModel};
use crate::render::bindings::{forward_derived_updates, Derived, SharedBindings};
use crate::render::geometry::RenderGeometry;
use crate::render::offscreen::PassMarks;
use crate::render::renderer::{
    FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::render::Classify;
use crate::target::TargetFormat;
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::context::IdleOnDrop;
use crate::vulkan::Context;

/// The view-aligned slicer for one volume, transfer table, compositing mode and target.
pub struct Slice3d {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    _idle: IdleOnDrop,
    target: TargetDesc,
    bindings: SharedBindings,
    passes: SlicePasses,
    shading: Option<ShadingModel>,
    classify: Classify,
    geometry: RenderGeometry,
    plans: FramePlans<SlicePlan>,
}

impl Slice3d {
    /// Builds what `compositing` needs, and nothing else: an accumulation image only for
    /// `under` (or a target of another format than `framebuffer`), the intermediate and the
    /// resolve pass only for `mip` / `minip`.
    pub fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        compositing: Compositing,
        framebuffer: TargetFormat,
        target: &TargetDesc,
        shading: Option<(ShadingModel, Gradients)>,
        classify: Classify,
    ) -> Result<Self> {
        target.validate(ctx)?;
        classify.check(compositing)?;
        // Shading applies to emission; MIP/MinIP and x-ray have no colour to shade.
        let shading = shading.filter(|_| compositing.is_emission_absorption());
        let gradients = shading.map(|(_, g)| g);
        let bindings = SharedBindings::new(
            ctx,
            (volume, transfer),
            FrameUniforms::BYTES,
            Derived {
                gradients,
                classify,
            },
            SlicePasses::own_bindings(compositing),
            (target.frames_in_flight, "slice3d"),
        )?;
        let shaders = SliceShaders {
            vertex: "slicing/slice.vert#view",
            fragment_prefix: "",
        };
        let passes = SlicePasses::new(
            ctx,
            &bindings,
            (compositing, framebuffer),
            target,
            gradients,
            (shaders, "slice3d"),
        )?;
        Ok(Self {
            _idle: IdleOnDrop(ctx.clone()),
            target: *target,
            bindings,
            passes,
            shading: shading.map(|(m, _)| m),
            geometry: RenderGeometry::new(volume, transfer),
            plans: FramePlans::new(target, "Slice3d"),
            classify,
        })
    }

    /// Frame `frame_index`'s slices, once prepared.
    pub fn plan(&self, frame_index: usize) -> Option<SlicePlan> {
        self.plans.get(frame_index)
    }

    /// The gradient volume, when shading uses precomputed gradients.
    pub fn gradients(&self) -> Option<&GradientVolume> {
        self.bindings.gradients.as_ref()
    }

    pub fn compositing(&self) -> Compositing {
        self.passes.compositing()
    }
}

impl Renderer for Slice3d {
    fn method(&self) -> Method {
        Method::Slice3d
    }

    fn target(&self) -> &TargetDesc {
        &self.target
    }

    forward_derived_updates!();

    /// Computes the frame's slice plan and writes its uniforms.
    fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan> {
        let view = SliceView::new(&frame.view, self.target.extent)?;
        let plan = SlicePlan::new(&view.rays, self.geometry.half_extent, frame.sampling)?;
        let mut uniforms = FrameUniforms::new(
            &self.geometry,
            &view,
            (view.rays.axis(), plan),
            self.shading.as_ref(),
            self.target.depth_uniform(),
        );
        uniforms.counts = self.passes.counts(plan.count, 0);
        // The pre-integration table's segment length (shaders/slicing/slice.frag).
        uniforms.spacing[3] = self.classify.preintegration().unwrap_or(0.0) as f32;
        self.bindings
            .write_uniforms(frame_index, &uniforms.to_bytes())?;
        self.plans.set(frame_index, plan)?;
        Ok(FramePlan {
            slices: Some(plan.count),
            passes: None,
        })
    }

    unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()> {
        let plan = self.plans.prepared(frame_index)?;
        let sets = [self
            .bindings
            .enter_frame(frame_index, target, &self.target)?];
        // SAFETY: upheld by the caller.
        unsafe { self.passes.cmd_draw(cmd, &sets, target, marks, plan.count) };
        Ok(())
    }
}

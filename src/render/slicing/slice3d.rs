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

use super::passes::{SliceShaders, SlicerCore};
use super::{SlicePlan, SliceView};
use crate::camera::box_corners;
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, Method, ShadingModel};
use crate::render::bindings::forward_derived_updates;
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
        compositing: Compositing,
        framebuffer: TargetFormat,
        target: &TargetDesc,
        shading: Option<(ShadingModel, Gradients)>,
        classify: Classify,
    ) -> Result<Self> {
        let shaders = SliceShaders {
            vertex: "slicing/slice.vert#view",
            fragment_prefix: "",
        };
        Ok(Self {
            _idle: IdleOnDrop(ctx.clone()),
            core: SlicerCore::new(
                ctx,
                textures,
                (compositing, framebuffer),
                (target, shading, classify),
                (&[], shaders, "slice3d"),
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

/// The smallest `|cos|` to the view direction that slice3d samples a view's rays at: its
/// planes are `1 / cos` times farther apart along a ray than along that direction, and from
/// inside the box at a view near 180° that grows without bound (at 175°, RMSE 0.09 against
/// the reference where raycast has 7e-5; at 178°, 0.42). 1/20: rays up to 87.1° from it, a
/// 170° view (its corners at 86.5°).
const MIN_COSINE: f64 = 0.05;

/// The smallest `|cos|` between the view direction and a ray of `rays` that can meet the box
/// of half-extent `half`. From outside, the rays that meet it lie in the cone of the
/// directions to its corners, whose smallest cosine is at a corner (the cosine's superlevel
/// sets are convex cones); from inside, or with a corner behind the eye, every ray of the view
/// may.
fn smallest_cosine_meeting_the_box(rays: &crate::view::ViewRays, half: glam::DVec3) -> f64 {
    let axis = rays.axis();
    let view = rays.smallest_cosine(axis);
    if !rays.perspective {
        return view;
    }
    let towards_corners = box_corners(half)
        .iter()
        .map(|c| (*c - rays.eye).normalize_or_zero().dot(axis))
        .fold(f64::INFINITY, f64::min);
    let inside = (rays.eye.abs() - half).max_element() < 0.0;
    if inside || towards_corners <= 0.0 {
        view
    } else {
        view.max(towards_corners)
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
    fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan> {
        let view = SliceView::new(&frame.view, self.core.target.extent)?;
        let plan = SlicePlan::new(&view.rays, self.core.geometry.half_extent, frame.sampling)?;
        let axis = view.rays.axis();
        let oblique = smallest_cosine_meeting_the_box(&view.rays, self.core.geometry.half_extent);
        if oblique < MIN_COSINE {
            return Err(Error::invalid(format!(
                "render.method = \"slice3d\" cannot draw this view: its rays up to {:.1} degrees from the view direction meet the slices {:.0} times farther apart than render.step (at most {:.0}); use raycast, or narrow camera.fov_y",
                oblique.acos().to_degrees(),
                1.0 / oblique,
                1.0 / MIN_COSINE
            )));
        }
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

    unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()> {
        let plan = self.plans.prepared(frame_index)?;
        // SAFETY: upheld by the caller.
        unsafe {
            self.core
                .cmd_draw(cmd, (frame_index, plan.count), target, marks, |_| Ok(()))
        }
    }
}

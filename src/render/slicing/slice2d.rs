//! Object-aligned 2D-texture slicing (`method = "slice2d"`, docs/MODEL.md §4).
//!
//! The volume as three stacks of 2D slices ([`SliceStacks`]), one per principal axis. Each
//! frame draws the stack whose axis is nearest the view direction (at a tie, the lower axis: x
//! before y before z), as quads perpendicular to that axis, `step` apart (or `slices` across
//! the box), in visibility order, with slice3d's blending. A plane at one of the
//! volume's slices reads that layer bilinearly; one between two (a step finer than the voxel
//! spacing) interpolates the two layers' bilinear samples, which together is trilinear
//! reconstruction on the plane; a coarser step passes over slices.
//!
//! The distance between samples along a ray is the step over the cosine of the ray's angle to
//! the axis, which changes with the view (the "inconsistent sampling rate"): the fragment
//! shader corrects opacity for it unless [`Slice2d::set_correction`] turns that off. The first
//! and last sample of a ray are clipped to the box, as in slice3d.

use ash::vk;
use glam::DVec3;

use super::passes::{SliceShaders, SlicerCore, SlicerDesc};
use super::{
    refuse_oblique_rays, smallest_cosine_meeting_the_box, SliceOptions, SlicePlan, SliceView,
};
use crate::error::{Error, Result};
use crate::model::{Compositing, Method, Sampling};
use crate::render::renderer::{
    FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::render::renderer::{PassMarks, Recording};
use crate::transfer::texture::TransferTexture;
use crate::view::ViewRays;
use crate::volume::gradient::GradientVolume;
use crate::volume::stacks::SliceStacks;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::context::FrameSlots;
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::Context;

/// Binding of the frame's stack (`shaders/slicing/slice.frag`), rewritten each frame.
pub(super) const STACK_BINDING: u32 = 12;

/// How near two components of the view direction must be to count as a tie (relative): far
/// above the rounding of a direction built from angles, far below any turn one can see.
const TIE: f64 = 1e-9;

/// The stack a view direction draws: the axis (0, 1, 2 for x, y, z) of the direction's
/// largest component, the lower axis where two tie (exactly 45°).
pub fn stack_axis(forward: DVec3) -> usize {
    let a = forward.abs().to_array();
    let beats = |i: usize, j: usize| a[i] >= a[j] * (1.0 - TIE);
    if beats(0, 1) && beats(0, 2) {
        0
    } else if beats(1, 2) {
        1
    } else {
        2
    }
}

/// Where one frame's planes lie: the stack, the planes along its axis (depths from the eye
/// along `±axis`, the sign of the view direction's component), how many of them lie behind
/// the eye, and the layers from one plane to the next.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StackPlan {
    pub axis: usize,
    /// The planes' normal: `±` the axis, along the view.
    pub normal: DVec3,
    pub slices: SlicePlan,
    /// Planes behind the eye along the axis (perspective views from inside the box's slab):
    /// only rays turning back along the axis see them, after the ones ahead.
    pub behind: u32,
    /// Layers from one plane to the next: 1 at the volume's own spacing, below 1 for
    /// intermediate planes, above for a coarser step.
    pub layer_step: f64,
    /// The planes' offset along the axis (box units) from the centres of the slabs of
    /// thickness `step` that tile the box: 0, or half a voxel back where an even whole
    /// number of voxel spacings would put the centres between slices. The slabs, shifted,
    /// still cover the box.
    pub shift: f64,
    /// How far sideways (box units) the view's most oblique ray runs from one plane to the
    /// next: the quads are grown by that, so that a ray grazing the box between two planes
    /// meets the plane whose slab holds the middle of its stretch in the box.
    pub sideways: f64,
}

impl StackPlan {
    /// The planes of `sampling` for `rays`, through a `dims` volume of box half-extent `half`.
    pub fn new(rays: &ViewRays, dims: [u32; 3], half: DVec3, sampling: Sampling) -> Result<Self> {
        let forward = rays.axis();
        let axis = stack_axis(forward);
        let mut normal = DVec3::ZERO;
        normal[axis] = forward[axis].signum();
        // From within the box's range along the axis, rays that turn from the planes ahead to
        // those behind run parallel to them in between: inside the eye's slab they cross no
        // plane, and no plane can stand for them. The corner rays span the view's directions,
        // so one of them turns back where any does.
        let inside_slab = rays.eye[axis].abs() < half[axis];
        let turns_back = rays.perspective
            && [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
                .iter()
                .any(|(x, y)| (rays.forward + *x * rays.right + *y * rays.up).dot(normal) <= 0.0);
        if inside_slab && turns_back {
            return Err(Error::invalid(format!(
                "render.method = \"slice2d\" cannot draw this view: from within the volume's extent along {}, some of its rays run parallel to the slices (they look 90 degrees or more away from that axis); use slice3d or raycast, or narrow camera.fov_y",
                ["x", "y", "z"][axis]
            )));
        }
        // Rays nearly parallel to the planes meet them far apart, and from just outside the
        // box one that grazes a face in may cross no plane in it (5e-4 above a face at 178°:
        // RMSE 0.18): refused as slice3d refuses them.
        let cosine = smallest_cosine_meeting_the_box(rays, half, normal);
        refuse_oblique_rays(
            "slice2d",
            cosine,
            &format!("the {} axis", ["x", "y", "z"][axis]),
            "use raycast, or narrow camera.fov_y",
        )?;
        let mut slices = SlicePlan::along(normal, rays.eye, half, sampling, false)?;
        let voxel = 2.0 * half[axis] / f64::from(dims[axis].max(1));
        let ratio = slices.spacing / voxel;
        // A step that is a whole number of voxel spacings (up to rounding) draws the volume's
        // own slices: every one, or every second, third, ... (a coarser step skips slices).
        let whole = ratio.round();
        let (layer_step, shift_layers) = if whole >= 1.0 && (ratio - whole).abs() <= TIE * ratio {
            // Slab centres fall on half layers for an even step: moved back half a voxel.
            let centred = 0.5 * whole - 0.5;
            (whole, centred.floor() - centred)
        } else {
            (ratio, 0.0)
        };
        let shift = shift_layers * voxel;
        // Depths along the normal: the shift moves every plane by it along the axis.
        slices.first_depth += normal[axis] * shift;
        // Moved back, the slabs may stop short of the box's far end (half a voxel of it): one
        // more plane, beyond the box, holds that strip, so that a ray whose stretch lies in it
        // alone (grazing the edge there) is still given to a plane (shaders/slicing/slice.frag).
        // In depth order along a normal towards -axis it is the nearest.
        let covered = -half[axis] + f64::from(slices.count) * slices.spacing + shift;
        if slices.count > 0 && covered < half[axis] * (1.0 - 1e-12) {
            slices.count += 1;
            if normal[axis] < 0.0 {
                slices.first_depth -= slices.spacing;
            }
        }
        let behind = if rays.perspective && slices.first_depth < 0.0 {
            (-slices.first_depth / slices.spacing)
                .ceil()
                .min(f64::from(slices.count)) as u32
        } else {
            0
        };
        // The most oblique ray that can meet the box: at most 1 / MIN_COSINE, or refused.
        let tangent = (1.0 - cosine * cosine).max(0.0).sqrt() / cosine;
        Ok(Self {
            axis,
            normal,
            slices,
            behind,
            layer_step,
            shift,
            sideways: slices.spacing * tangent,
        })
    }
}

/// The in-plane axes of the stack across `axis`: its layers' texture u and v.
fn in_plane_axes(axis: usize) -> (DVec3, DVec3) {
    match axis {
        0 => (DVec3::Y, DVec3::Z),
        1 => (DVec3::X, DVec3::Z),
        _ => (DVec3::X, DVec3::Y),
    }
}

/// The object-aligned slicer for one volume, transfer table, compositing mode and target.
pub struct Slice2d {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    /// Declares frames complete and notes those recorded (`vulkan::retire`).
    slots: FrameSlots,
    core: SlicerCore,
    stacks: SliceStacks,
    correction: bool,
    plans: FramePlans<StackPlan>,
}

/// Why object-aligned slicing refuses a bricked volume.
pub const SLICE2D_REFUSES_BRICKS: &str = "its stacks are three copies of the volume, one 2D array per axis, each in one image (set volume.bricks = false, or use slice3d)";

impl Slice2d {
    /// Builds the three stacks (of the scalars, or under [`crate::render::Classify::Pre`] of the classified
    /// voxels) and what `compositing` needs, as [`super::Slice3d::new`]. Opacity is corrected
    /// for the ray's length between planes until [`Self::set_correction`] says otherwise.
    pub fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        options: SliceOptions,
        target: &TargetDesc,
    ) -> Result<Self> {
        if volume.bricks().is_some() {
            return Err(Error::invalid(format!(
                "slice2d cannot render a bricked volume: {SLICE2D_REFUSES_BRICKS}"
            )));
        }
        let shaders = SliceShaders {
            vertex: "slicing/slice.vert#stack",
            fragment_prefix: "stack_",
        };
        let core = SlicerCore::new(
            ctx,
            (volume, transfer),
            (&options, target),
            &SlicerDesc {
                own: &[(STACK_BINDING, BindingKind::Sampled)],
                shaders,
                name: "slice2d",
            },
        )?;
        let source = match &core.bindings.classified {
            Some(classified) => (classified.image(), classified.sampler().raw()),
            None => (volume.image(), volume.sampler().raw()),
        };
        let stacks = SliceStacks::build(ctx, source, volume.dims())?;
        // Every frame's set holds a stack from the start; each frame binds its own.
        core.bindings.write_image(
            STACK_BINDING,
            stacks.stack(2).view(),
            stacks.sampler().raw(),
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        Ok(Self {
            slots: FrameSlots::new(ctx),
            core,
            stacks,
            correction: true,
            plans: FramePlans::new(target, "Slice2d"),
        })
    }

    /// Whether frames prepared from now on correct each sample's opacity for the length of
    /// ray between planes (on by default). Off, every sample stands for the slice spacing, as
    /// if each ray were along the axis: the error the correction removes, to measure.
    pub fn set_correction(&mut self, on: bool) {
        self.correction = on;
    }

    /// Frame `frame_index`'s planes, once prepared.
    pub fn plan(&self, frame_index: usize) -> Option<StackPlan> {
        self.plans.get(frame_index)
    }

    /// The three stacks (their memory: [`SliceStacks::gpu_bytes`]).
    pub fn stacks(&self) -> &SliceStacks {
        &self.stacks
    }

    /// The gradient volume, when shading uses precomputed gradients.
    pub fn gradients(&self) -> Option<&GradientVolume> {
        self.core.bindings.gradients.as_ref()
    }

    pub fn compositing(&self) -> Compositing {
        self.core.passes.compositing()
    }

    /// Whether the stacks hold classified voxels, refilled when the transfer function changes.
    fn stacks_follow_transfer(&self) -> bool {
        self.core.bindings.classified.is_some()
    }
}

impl Renderer for Slice2d {
    fn method(&self) -> Method {
        Method::Slice2d
    }

    fn target(&self) -> &TargetDesc {
        &self.core.target
    }

    /// Picks the stack, places the planes and writes the frame's uniforms.
    unsafe fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan> {
        // SAFETY: the caller's promise: the slot's previous submission completed.
        unsafe { self.slots.completed(frame_index) };
        let view = SliceView::new(&frame.view, self.core.target.extent)?;
        let geometry = &self.core.geometry;
        let plan = StackPlan::new(
            &view.rays,
            geometry.dims,
            geometry.half_extent,
            frame.sampling,
        )?;
        let mut uniforms = self
            .core
            .uniforms(&view, (plan.normal, plan.slices), plan.behind);
        let (u, v) = in_plane_axes(plan.axis);
        let layers = geometry.dims[plan.axis] as f32;
        uniforms.stack_u = [u.x as f32, u.y as f32, u.z as f32, layers];
        uniforms.stack_v = [
            v.x as f32,
            v.y as f32,
            v.z as f32,
            f32::from(u8::from(self.correction)),
        ];
        let voxel = 2.0 * geometry.half_extent[plan.axis] / f64::from(geometry.dims[plan.axis]);
        let first_layer = 0.5 * plan.layer_step - 0.5 + plan.shift / voxel;
        uniforms.stack_layers = [
            first_layer as f32,
            plan.layer_step as f32,
            plan.sideways as f32,
            plan.shift as f32,
        ];
        self.core.commit_frame(
            (&mut self.plans, plan),
            frame_index,
            &uniforms,
            plan.slices.count,
        )
    }

    /// Records `recording`'s part of prepared frame `frame_index`, from the stack its plan
    /// chose.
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
        let stack = self.stacks.stack(plan.axis).view();
        let sampler = self.stacks.sampler().raw();
        let bind = |bindings: &crate::render::bindings::SharedBindings| {
            bindings.write_frame_image(
                frame_index,
                STACK_BINDING,
                (stack, sampler),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            )
        };
        // SAFETY: upheld by the caller.
        unsafe {
            self.core.cmd_record(
                cmd,
                (frame_index, plan.slices.count, recording),
                (target, marks),
                (&self.slots, self),
                bind,
            )
        }
    }

    fn resize(&mut self, extent: vk::Extent2D) -> Result<()> {
        self.core.resize(extent)?;
        self.plans.clear();
        Ok(())
    }

    /// Recomputes the gradients and the classified volume, where there are, then refills the
    /// stacks.
    unsafe fn cmd_volume_changed(&self, cmd: vk::CommandBuffer) {
        // SAFETY: forwarded from the caller.
        unsafe {
            self.core.bindings.cmd_volume_changed(cmd);
            self.stacks.cmd_rebuild(cmd);
        }
    }

    /// Reclassifies and refills the stacks (pre), or rebuilds the pre-integration table.
    unsafe fn transfer_changed(&mut self) -> Result<()> {
        // SAFETY: forwarded from the caller.
        unsafe { self.core.bindings.transfer_changed()? };
        if self.stacks_follow_transfer() {
            // SAFETY: the classified volume and the stacks are ours.
            unsafe { self.stacks.rebuild()? };
        }
        Ok(())
    }

    unsafe fn cmd_transfer_changed(&self, cmd: vk::CommandBuffer) {
        // SAFETY: forwarded from the caller.
        unsafe {
            self.core.bindings.cmd_transfer_changed(cmd);
            if self.stacks_follow_transfer() {
                self.stacks.cmd_rebuild(cmd);
            }
        }
    }
}

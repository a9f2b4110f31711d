//! What the two plain slicers ([`super::Slice3d`], [`super::Slice2d`]) share: their bindings,
//! shading and classification ([`SlicerCore`]), and once their planes are placed, the slice
//! pipeline and where its fragments blend ([`SlicePasses`]).
//!
//! Fixed-function blending composites, in the order the planes are drawn:
//! - `under`: front to back into an accumulation image, then composited over the target;
//! - `over`: back to front, straight onto the target when it has the framebuffer format
//!   (else through an accumulation image);
//! - `xray`: attenuation of the target, in any order (straight, or as `over`);
//! - `mip` / `minip`: the extremum of `s` with `VK_BLEND_OP_MAX` / `MIN` into an intermediate
//!   image of the framebuffer format, then a resolve pass that classifies it and blends it
//!   over the target.
//!
//! Each plane is drawn in two parts when there is no host depth (docs/MODEL.md, "Interior
//! samples"; `shaders/slicing/slice.vert`): first its interior, where neither of a sample's
//! neighbours along the ray is cut by the box, with a fragment shader that needs no clipping;
//! then its ring, the rest of its proxy polygon in six convex pieces that overlap the interior
//! a little, with the exactly clipped shader. Both mark the pixels they draw in a stencil image
//! with the plane's parity (1 or 2), and the ring's early stencil test passes the pixels
//! already marked for its plane by, so overlapping parts draw a pixel once. A pixel's mark
//! equals the drawn plane's only where that plane drew it: its ray's planes within the box are
//! consecutive, and each drew it.

use ash::vk;

use super::{FrameUniforms, SliceOptions, SlicePlan, SliceView};
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, ShadingModel};
use std::cell::RefCell;

use crate::render::bindings::{Derived, Pass, SharedBindings};
use crate::render::blend;
use crate::render::composite::{
    cmd_begin_onto_target, cmd_enter_target, cmd_set_region, onto_target, Accumulation,
};
use crate::render::geometry::RenderGeometry;
use crate::render::renderer::{end_pass, PassMarks};
use crate::render::renderer::{FramePlan, FramePlans, Recording, TargetDesc, TargetView};
use crate::render::Classify;
use crate::target::{RenderTarget, TargetFormat};
use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{cmd_image_barrier, cmd_image_barriers, image_barrier_aspect};
use crate::vulkan::context::FrameSlots;
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline, StencilDesc};
use crate::vulkan::rendering::{cmd_begin_rendering_in, cmd_begin_rendering_with_stencil, Load};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler};

/// Binding of the MIP/MinIP intermediate image, read by the resolve pass.
pub(super) const EXTREMUM_BINDING: u32 = 3;

/// Where the slices blend.
enum Blending {
    /// Straight onto the host's target.
    Direct,
    /// Into an accumulation image, then composited.
    Accumulated(Accumulation),
    /// The extremum of `s` into an intermediate, then resolved over the target.
    Extremum {
        intermediate: RenderTarget,
        sampler: Sampler,
        resolve: Pipeline,
    },
}

/// The shaders of a slicer: its vertex shader (variant; with `_interior` or `_ring` appended,
/// the one of its planes' interiors or rings) and the prefix of its `slicing/slice.frag`
/// variants (`""` or `"stack_"`; `interior_` follows it for the interiors').
#[derive(Clone, Copy, Debug)]
pub(crate) struct SliceShaders {
    pub vertex: &'static str,
    pub fragment_prefix: &'static str,
}

/// What a slicer adds to a plain slicer's core: its own bindings, its shaders, its name.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SlicerDesc<'a> {
    pub own: &'a [(u32, BindingKind)],
    pub shaders: SliceShaders,
    pub name: &'a str,
}

/// What a slicer's passes draw: how they composite, the format an accumulation image takes,
/// the gradients of shading (`None` unshaded), and the slicer's shaders and name.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SlicePassesDesc<'a> {
    pub compositing: Compositing,
    pub framebuffer: TargetFormat,
    pub gradients: Option<Gradients>,
    pub shaders: SliceShaders,
    pub name: &'a str,
}

/// A plain slicer's bindings, passes, shading and classification for one volume, transfer
/// table, compositing mode and target.
pub(crate) struct SlicerCore {
    pub(crate) target: TargetDesc,
    pub(crate) bindings: SharedBindings,
    pub(crate) passes: SlicePasses,
    pub(crate) shading: Option<ShadingModel>,
    pub(crate) classify: Classify,
    pub(crate) geometry: RenderGeometry,
}

impl SlicerCore {
    /// Checks the target and the classification against the compositing of `options`, then
    /// builds the bindings (with the slicer's own, and an extremum's) and the passes of its
    /// shaders. Shading applies to emission; MIP/MinIP and x-ray have no colour to shade.
    pub(crate) fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        (options, target): (&SliceOptions, &TargetDesc),
        slicer: &SlicerDesc<'_>,
    ) -> Result<Self> {
        let SliceOptions {
            compositing,
            framebuffer,
            shading,
            classify,
        } = *options;
        let SlicerDesc { own, shaders, name } = *slicer;
        target.validate(ctx)?;
        classify.check(compositing)?;
        let shading = shading.filter(|_| compositing.is_emission_absorption());
        let gradients = shading.map(|(_, g)| g);
        let mut bindings_own = own.to_vec();
        bindings_own.extend_from_slice(SlicePasses::own_bindings(compositing));
        let bindings = SharedBindings::new::<FrameUniforms>(
            ctx,
            (volume, transfer),
            Derived {
                gradients,
                classify,
            },
            &bindings_own,
            (target.frames_in_flight, name),
        )?;
        let passes = SlicePasses::new(
            ctx,
            &bindings,
            target,
            &SlicePassesDesc {
                compositing,
                framebuffer,
                gradients,
                shaders,
                name,
            },
        )?;
        Ok(Self {
            target: *target,
            bindings,
            passes,
            shading: shading.map(|(m, _)| m),
            classify,
            geometry: RenderGeometry::new(volume, transfer),
        })
    }

    /// The uniforms of planes along `axis` as `plan` says, seen by `view`, with the slicer's
    /// `counts.w` (all but what the slicer adds of its own).
    pub(crate) fn uniforms(
        &self,
        view: &SliceView,
        (axis, plan): (glam::DVec3, SlicePlan),
        counts_w: u32,
    ) -> FrameUniforms {
        let mut uniforms = FrameUniforms::new(
            &self.geometry,
            view,
            (axis, plan),
            self.shading.as_ref(),
            self.target.depth_uniform(),
        );
        uniforms.counts = self.passes.counts(plan.count, counts_w);
        // The pre-integration table's segment length (shaders/slicing/slice.frag).
        uniforms.spacing[3] = self.classify.preintegration().unwrap_or(0.0) as f32;
        uniforms
    }

    /// Writes frame `frame_index`'s `uniforms` and keeps its `plan` of `count` planes.
    pub(crate) fn commit_frame<P: Copy>(
        &mut self,
        (plans, plan): (&mut FramePlans<P>, P),
        frame_index: usize,
        uniforms: &FrameUniforms,
        count: u32,
    ) -> Result<FramePlan> {
        self.bindings.write_uniforms(frame_index, uniforms)?;
        plans.set(frame_index, plan)?;
        Ok(FramePlan {
            slices: Some(count),
            passes: None,
        })
    }

    /// Records `recording`'s part of frame `frame_index`'s `count` planes onto `target`
    /// (checked by the slicer's `FramePlans::for_recording`). Before the last pass it notes
    /// the frame's slot in `slots`, records
    /// `renderer`'s `cmd_transfer_changed` where the transfer table was replaced, and `bind`
    /// points the frame's set at what the slicer chose for it.
    ///
    /// # Safety
    /// As [`crate::render::Renderer::cmd_draw`] for [`Recording::Whole`], and as
    /// `cmd_draw_before_scope` and `cmd_draw_in_scope` for the others.
    pub(crate) unsafe fn cmd_record(
        &self,
        cmd: vk::CommandBuffer,
        (frame_index, count, recording): (usize, u32, Recording),
        (target, marks): (&TargetView, Option<&PassMarks>),
        (slots, renderer): (&FrameSlots, &dyn crate::render::Renderer),
        bind: impl FnOnce(&SharedBindings) -> Result<()>,
    ) -> Result<()> {
        // A transfer function without opacity adds nothing anywhere: no plane is drawn (the
        // accumulation or extremum image is still cleared and composited, adding nothing).
        let count = if self.geometry.transparent() {
            0
        } else {
            count
        };
        if recording == Recording::InScope {
            let sets = [self.bindings.set(frame_index)?];
            // SAFETY: upheld by the caller.
            unsafe { self.passes.cmd_in_scope(cmd, &sets, target, count) };
            return Ok(());
        }
        self.passes.fit(target)?;
        // SAFETY: upheld by the caller (outside a rendering scope, after the table's update).
        let set = unsafe {
            self.bindings
                .cmd_enter_frame(cmd, frame_index, target, (slots, renderer))
        }?;
        let sets = [set];
        bind(&self.bindings)?;
        // SAFETY: upheld by the caller.
        unsafe {
            if recording == Recording::Whole {
                self.passes.cmd_draw(cmd, &sets, target, marks, count);
            } else {
                self.passes
                    .cmd_before_scope(cmd, &sets, target, marks, count);
            }
        }
        Ok(())
    }

    /// Makes the slicer draw into a target of `extent` (`Renderer::resize`).
    pub(crate) fn resize(&mut self, extent: vk::Extent2D) -> Result<()> {
        let ctx = self.passes.ctx.clone();
        let target = self.target.resized(&ctx, extent)?;
        self.passes.resize(&ctx, &self.bindings, extent)?;
        self.target = target;
        Ok(())
    }
}

/// The slice pipeline and its blending, for one compositing mode and target.
pub(crate) struct SlicePasses {
    ctx: Context,
    compositing: Compositing,
    slices: Pipeline,
    blending: Blending,
    interiors: Option<Interiors>,
}

/// The planes' interiors' pipeline and the stencil image that marks their pixels.
struct Interiors {
    pipeline: Pipeline,
    /// At least as large as the area the planes are drawn in (a region of the host's image
    /// for slices drawn straight onto it: it grows to the region's far corner).
    stencil: RefCell<Image>,
    /// The stencil's format and samples (the slices' colour attachment's).
    format: vk::Format,
    samples: vk::SampleCountFlags,
    name: String,
}

impl Interiors {
    fn stencil(
        ctx: &Context,
        (format, samples): (vk::Format, vk::SampleCountFlags),
        [width, height]: [u32; 2],
        name: &str,
    ) -> Result<Image> {
        Image::new(
            ctx,
            ImageDesc::new_2d(format, [width, height])
                .usage(vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT)
                .samples(samples)
                .role(Role::IntermediateTarget),
            &format!("{name} interior stencil"),
        )
    }

    /// Replaces the stencil by one covering `[width, height]` from the origin, unless it does.
    fn cover(&self, ctx: &Context, [width, height]: [u32; 2]) -> Result<()> {
        let extent = self.stencil.borrow().extent();
        if extent.width < width || extent.height < height {
            let size = [extent.width.max(width), extent.height.max(height)];
            *self.stencil.borrow_mut() =
                Self::stencil(ctx, (self.format, self.samples), size, &self.name)?;
        }
        Ok(())
    }
}

/// The stencil formats the interiors' marks can use, smallest first.
const STENCIL_FORMATS: [vk::Format; 3] = [
    vk::Format::S8_UINT,
    vk::Format::D24_UNORM_S8_UINT,
    vk::Format::D32_SFLOAT_S8_UINT,
];

/// What the stencil holds before a frame's first plane: no plane's mark.
const NO_PLANE: u32 = 0;

/// The mark of the pixels plane `plane` drew: its parity, never [`NO_PLANE`].
fn plane_mark(plane: u32) -> u32 {
    1 + (plane & 1)
}

/// The stencil format of the planes' interiors' marks, or `None` where the slicer draws no
/// interiors: interiors need the rays to end at the box alone, not with a host's depth.
fn interior_stencil_format(ctx: &Context, target: &TargetDesc) -> Option<vk::Format> {
    STENCIL_FORMATS
        .into_iter()
        .find(|&f| {
            ctx.format_features(f)
                .contains(vk::FormatFeatureFlags::DEPTH_STENCIL_ATTACHMENT)
        })
        .filter(|_| target.depth_format.is_none())
}

/// The fixed-function blend of each plane into the framebuffer.
fn slice_blend(compositing: Compositing) -> vk::PipelineColorBlendAttachmentState {
    match compositing {
        Compositing::Under => blend::under(),
        Compositing::Over => blend::over(),
        Compositing::XRay => blend::attenuate(),
        Compositing::Mip => blend::extremum(vk::BlendOp::MAX),
        Compositing::MinIp => blend::extremum(vk::BlendOp::MIN),
    }
}

/// The `slicing/slice.frag` variant (after the slicer's prefix) of a compositing mode and
/// shading's gradients.
fn fragment_variant(is_extremum: bool, gradients: Option<Gradients>) -> &'static str {
    match (is_extremum, gradients) {
        (true, _) => "scalar",
        (false, None) => "emission",
        (false, Some(Gradients::OnTheFly)) => "emission_shaded",
        (false, Some(Gradients::Precomputed)) => "emission_shaded_gradients",
    }
}

/// The pieces of a plane's ring (`shaders/slicing/slice.vert`), one instance each.
const RING_PIECES: u32 = 6;

impl SlicePasses {
    /// The bindings of the slicers' own that `compositing` needs (the intermediate of an
    /// extremum), to declare with the shared ones.
    pub(crate) fn own_bindings(compositing: Compositing) -> &'static [(u32, BindingKind)] {
        if compositing.is_extremum() {
            &[(EXTREMUM_BINDING, BindingKind::Sampled)]
        } else {
            &[]
        }
    }

    /// Builds what `desc.compositing` needs, and nothing else: an accumulation image only for
    /// `under` (or a target of another format than `desc.framebuffer`), the intermediate and
    /// the resolve pass only for `mip` / `minip`.
    pub(crate) fn new(
        ctx: &Context,
        bindings: &SharedBindings,
        target: &TargetDesc,
        desc: &SlicePassesDesc<'_>,
    ) -> Result<Self> {
        let SlicePassesDesc {
            compositing,
            framebuffer,
            gradients,
            shaders,
            name,
        } = *desc;
        let is_extremum = compositing.is_extremum();
        let layouts = [bindings.layout()];
        let stencil_format = interior_stencil_format(ctx, target);
        // In the host's scope there is no stencil of the slicer's own: planes with interiors
        // are drawn into an accumulation image instead.
        let direct = matches!(compositing, Compositing::Over | Compositing::XRay)
            && framebuffer.vk() == target.color_format
            && !(target.host_scope.is_some() && stencil_format.is_some());
        let slice_pass = if direct {
            Pass::OntoTarget
        } else {
            Pass::Intermediate
        };
        let constants = bindings.fragment_constants(compositing, target, slice_pass);
        let onto_constants = bindings.fragment_constants(compositing, target, Pass::OntoTarget);
        let stencil_test = |compare, pass, write_mask| {
            stencil_format.map(|format| StencilDesc {
                format,
                compare,
                pass,
                write_mask,
            })
        };
        let graphics = |(vertex_shader, fragment_shader): (&str, &str),
                        (topology, onto),
                        format,
                        blend,
                        stencil| {
            let formats = [format];
            let desc = GraphicsDesc {
                topology,
                fragment_constants: if onto == Pass::OntoTarget {
                    &onto_constants
                } else {
                    &constants
                },
                stencil,
                ..GraphicsDesc::new(vertex_shader, fragment_shader, &layouts, &formats, blend)
            };
            let desc = match onto {
                Pass::OntoTarget => onto_target(desc, target),
                Pass::Intermediate => desc,
            };
            Pipeline::graphics(ctx, &desc)
        };
        let blending = if is_extremum {
            let intermediate = RenderTarget::intermediate(ctx, target.extent, framebuffer)?;
            let sampler = Sampler::nearest_clamp(ctx, &format!("{name} extremum sampler"))?;
            bindings.write_image(
                EXTREMUM_BINDING,
                intermediate.image().view(),
                sampler.raw(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
            let resolve = graphics(
                ("common/fullscreen.vert", "slicing/resolve_extremum.frag"),
                (vk::PrimitiveTopology::TRIANGLE_LIST, Pass::OntoTarget),
                target.color_format,
                blend::over(),
                None,
            )?;
            Blending::Extremum {
                intermediate,
                sampler,
                resolve,
            }
        } else if direct {
            Blending::Direct
        } else {
            Blending::Accumulated(Accumulation::new(
                ctx,
                framebuffer,
                target,
                compositing,
                name,
            )?)
        };
        let slice_blend = slice_blend(compositing);
        let variant = fragment_variant(is_extremum, gradients);
        let prefix = shaders.fragment_prefix;
        let fragment = format!("slicing/slice.frag#{prefix}{variant}");
        let slice_format = match blending {
            Blending::Direct => target.color_format,
            _ => framebuffer.vk(),
        };
        let fan = vk::PrimitiveTopology::TRIANGLE_FAN;
        let vertex = match stencil_format {
            Some(_) => format!("{}_ring", shaders.vertex),
            None => shaders.vertex.to_string(),
        };
        let slices = graphics(
            (&vertex, &fragment),
            (fan, slice_pass),
            slice_format,
            slice_blend,
            stencil_test(vk::CompareOp::NOT_EQUAL, vk::StencilOp::REPLACE, u32::MAX),
        )?;
        let interiors = match stencil_format {
            Some(format) => {
                let vertex = format!("{}_interior", shaders.vertex);
                let fragment = format!("slicing/slice.frag#{prefix}interior_{variant}");
                let pipeline = graphics(
                    (&vertex, &fragment),
                    (fan, slice_pass),
                    slice_format,
                    slice_blend,
                    stencil_test(vk::CompareOp::ALWAYS, vk::StencilOp::REPLACE, u32::MAX),
                )?;
                let samples = match slice_pass {
                    Pass::OntoTarget => target.samples,
                    Pass::Intermediate => vk::SampleCountFlags::TYPE_1,
                };
                let counts = ctx.limits().framebuffer_stencil_sample_counts;
                if !counts.contains(samples) {
                    return Err(Error::DeviceLimit {
                        what: format!("{name}: planes' interiors marked at {samples:?} samples"),
                        reason: format!("the device renders stencil with {counts:?}"),
                    });
                }
                let size = [target.extent.width, target.extent.height];
                let stencil = Interiors::stencil(ctx, (format, samples), size, name)?;
                Some(Interiors {
                    pipeline,
                    stencil: RefCell::new(stencil),
                    format,
                    samples,
                    name: name.to_owned(),
                })
            }
            None => None,
        };
        Ok(Self {
            ctx: ctx.clone(),
            compositing,
            slices,
            blending,
            interiors,
        })
    }

    pub(crate) fn compositing(&self) -> Compositing {
        self.compositing
    }

    /// `counts` of `shaders/common/frame.glsl` for `count` planes: whether they are drawn
    /// back to front, and the coverage a scalar pass writes; `w` is the slicer's.
    pub(crate) fn counts(&self, count: u32, w: u32) -> [u32; 4] {
        let back_to_front = u32::from(self.compositing == Compositing::Over);
        let coverage = u32::from(self.compositing != Compositing::MinIp);
        [count, back_to_front, coverage, w]
    }

    /// Records `count` planes (6-vertex fans, one instance each) blended onto `target`, with
    /// the frame's descriptor `sets`, in scopes of its own.
    ///
    /// # Safety
    /// As [`crate::render::Renderer::cmd_draw`]; `sets` are the frame's, prepared.
    pub(crate) unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        sets: &[vk::DescriptorSet],
        target: &TargetView,
        marks: Option<&PassMarks>,
        count: u32,
    ) {
        let device = self.ctx.device();
        // SAFETY: upheld by the caller; the intermediate images are this slicer's own.
        unsafe {
            if let Blending::Direct = self.blending {
                cmd_enter_target(device, cmd, target);
                let area = target.region();
                self.cmd_slices(cmd, sets, (target.view, Load::Keep, area), marks, count);
                return;
            }
            self.cmd_before_scope(cmd, sets, target, marks, count);
            cmd_begin_onto_target(device, cmd, target);
            self.cmd_in_scope(cmd, sets, target, count);
            device.cmd_end_rendering(cmd);
            end_pass(marks, cmd, self.last_pass());
        }
    }

    /// Makes the interiors' stencil cover `target`'s region where the planes are drawn
    /// straight onto it: a stencil of the region's far corner is made the first time a region
    /// reaches past the one there is.
    pub(crate) fn fit(&self, target: &TargetView) -> Result<()> {
        match (&self.blending, &self.interiors) {
            (Blending::Direct, Some(interiors)) => {
                let area = target.region();
                let corner = [
                    area.offset.x as u32 + area.extent.width,
                    area.offset.y as u32 + area.extent.height,
                ];
                interiors.cover(&self.ctx, corner)
            }
            _ => Ok(()),
        }
    }

    /// The name of the last pass onto the target, for the marks.
    fn last_pass(&self) -> &'static str {
        match self.blending {
            Blending::Direct => "slices",
            Blending::Accumulated(_) => "composite",
            Blending::Extremum { .. } => "resolve",
        }
    }

    /// Everything but the last pass onto the target, outside a rendering scope: the entry
    /// barrier and, where the planes are drawn into an image of the slicer's own, the planes.
    ///
    /// # Safety
    /// As [`Self::cmd_draw`].
    pub(crate) unsafe fn cmd_before_scope(
        &self,
        cmd: vk::CommandBuffer,
        sets: &[vk::DescriptorSet],
        target: &TargetView,
        marks: Option<&PassMarks>,
        count: u32,
    ) {
        let device = self.ctx.device();
        let whole = vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent: target.region().extent,
        };
        // SAFETY: upheld by the caller; the intermediate images are this slicer's own.
        unsafe {
            cmd_enter_target(device, cmd, target);
            match &self.blending {
                Blending::Direct => {}
                Blending::Accumulated(accumulation) => {
                    accumulation.cmd_begin(device, cmd);
                    let colour = (accumulation.view(), Load::Clear([0.0; 4]), whole);
                    self.cmd_slices(cmd, sets, colour, marks, count);
                    accumulation.cmd_finish(device, cmd);
                }
                Blending::Extremum { intermediate, .. } => {
                    let image = intermediate.image().raw();
                    let clear = if self.compositing == Compositing::MinIp {
                        [1.0; 4]
                    } else {
                        [0.0; 4]
                    };
                    cmd_image_barrier(
                        device,
                        cmd,
                        image,
                        (Access::Reused, Access::ColorAttachment),
                    );
                    let colour = (intermediate.image().view(), Load::Clear(clear), whole);
                    self.cmd_slices(cmd, sets, colour, marks, count);
                    cmd_image_barrier(
                        device,
                        cmd,
                        image,
                        (Access::ColorAttachment, Access::FragmentSampled),
                    );
                }
            }
        }
    }

    /// The last pass onto `target`, in a scope begun on it: the planes themselves (straight
    /// onto it, with no interiors of their own), the composite, or the extremum's resolve.
    ///
    /// # Safety
    /// As [`Self::cmd_draw`], inside a scope on `target` after [`Self::cmd_before_scope`].
    pub(crate) unsafe fn cmd_in_scope(
        &self,
        cmd: vk::CommandBuffer,
        sets: &[vk::DescriptorSet],
        target: &TargetView,
        count: u32,
    ) {
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            match &self.blending {
                Blending::Direct => {
                    cmd_set_region(device, cmd, target);
                    self.slices.bind(cmd, sets);
                    device.cmd_draw(cmd, 6, count, 0, 0);
                }
                Blending::Accumulated(accumulation) => {
                    accumulation.cmd_draw_composite(device, cmd, target);
                }
                Blending::Extremum { resolve, .. } => {
                    cmd_set_region(device, cmd, target);
                    resolve.bind(cmd, sets);
                    device.cmd_draw(cmd, 3, 1, 0, 0);
                }
            }
        }
    }

    /// The planes blended into `colour` over `area`, in a scope of their own (with the
    /// interiors' stencil where they have one), marked as "slices".
    ///
    /// # Safety
    /// As [`Self::cmd_draw`]; `colour`'s view is in `COLOR_ATTACHMENT_OPTIMAL`.
    unsafe fn cmd_slices(
        &self,
        cmd: vk::CommandBuffer,
        sets: &[vk::DescriptorSet],
        (view, load, area): (vk::ImageView, Load, vk::Rect2D),
        marks: Option<&PassMarks>,
        count: u32,
    ) {
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            match &self.interiors {
                Some(interiors) => {
                    self.cmd_draw_with_interiors(cmd, sets, (view, load), area, interiors, count);
                }
                None => {
                    cmd_begin_rendering_in(device, cmd, area, &[(view, load)], None);
                    self.slices.bind(cmd, sets);
                    device.cmd_draw(cmd, 6, count, 0, 0);
                }
            }
            device.cmd_end_rendering(cmd);
            end_pass(marks, cmd, "slices");
        }
    }

    /// Replaces the images of the target's size by ones of `extent`; the frames' sets are
    /// pointed at a new extremum image as each is next recorded.
    pub(crate) fn resize(
        &mut self,
        ctx: &Context,
        bindings: &SharedBindings,
        extent: vk::Extent2D,
    ) -> Result<()> {
        // Everything that can fail first, so that a failed resize leaves the slicer as it was.
        let size = [extent.width, extent.height];
        let stencil = match &self.interiors {
            Some(i) => Some(Interiors::stencil(
                ctx,
                (i.format, i.samples),
                size,
                &i.name,
            )?),
            None => None,
        };
        match &mut self.blending {
            Blending::Direct => {}
            Blending::Accumulated(accumulation) => accumulation.resize(ctx, extent)?,
            Blending::Extremum {
                intermediate,
                sampler,
                ..
            } => {
                let resized = RenderTarget::intermediate(ctx, extent, intermediate.format())?;
                *intermediate = resized;
                bindings.write_image_later(
                    EXTREMUM_BINDING,
                    intermediate.image().view(),
                    sampler.raw(),
                    vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
                );
            }
        }
        if let (Some(interiors), Some(stencil)) = (&self.interiors, stencil) {
            *interiors.stencil.borrow_mut() = stencil;
        }
        Ok(())
    }

    /// Begins rendering into `colour` over `area` with the interiors' stencil and records each
    /// of the `count` planes in two draws: its interior, then its ring, both marking the
    /// pixels they draw, the ring's passing by those marked already. Leaves the rendering
    /// scope open.
    ///
    /// # Safety
    /// As [`Self::cmd_draw`].
    unsafe fn cmd_draw_with_interiors(
        &self,
        cmd: vk::CommandBuffer,
        sets: &[vk::DescriptorSet],
        colour: (vk::ImageView, Load),
        area: vk::Rect2D,
        interiors: &Interiors,
        count: u32,
    ) {
        let device = self.ctx.device();
        let stencil = interiors.stencil.borrow();
        // SAFETY: upheld by the caller; the stencil image is this slicer's own, and an earlier
        // frame's use of it is waited for.
        unsafe {
            cmd_image_barriers(
                device,
                cmd,
                &[image_barrier_aspect(
                    stencil.raw(),
                    stencil.desc().aspect(),
                    Access::Reused,
                    Access::DepthAttachment,
                )],
            );
            cmd_begin_rendering_with_stencil(
                device,
                cmd,
                area,
                &[colour],
                (stencil.view(), NO_PLANE),
            );
            // Both pipelines' layouts are the bindings' one, so the sets stay bound.
            interiors.pipeline.bind(cmd, sets);
            for plane in 0..count {
                device.cmd_set_stencil_reference(
                    cmd,
                    vk::StencilFaceFlags::FRONT_AND_BACK,
                    plane_mark(plane),
                );
                interiors.pipeline.bind(cmd, &[]);
                device.cmd_draw(cmd, 6, 1, 0, plane);
                self.slices.bind(cmd, &[]);
                device.cmd_draw(cmd, 6, RING_PIECES, 0, plane * RING_PIECES);
            }
        }
    }
}

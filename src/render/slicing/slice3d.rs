//! View-aligned 3D-texture slicing (`method = "slice3d"`).
//!
//! Planes perpendicular to the view direction, `step` apart (or `slices` across the box's depth
//! range), drawn in visibility order with one instanced draw: the vertex shader intersects each
//! plane with the box (`shaders/slicing/slice.vert`), so no slice geometry exists on the CPU.
//! The fragment shader classifies after interpolation and corrects opacity for the ray length
//! its sample stands for; fixed-function blending composites:
//! - `under`: front to back into an accumulation image, then composited over the target;
//! - `over`: back to front, straight onto the target when it has the framebuffer format
//!   (else through an accumulation image);
//! - `xray`: attenuation of the target, in any order (straight, or as `over`);
//! - `mip` / `minip`: the extremum of `s` with `VK_BLEND_OP_MAX` / `MIN` into an intermediate
//!   image of the framebuffer format, then a resolve pass that classifies it and blends it
//!   over the target.
//!
//! Every slice fragment stops at the host's depth (docs/MODEL.md §9): a sample behind the
//! opaque surface is discarded, the one whose stretch the surface cuts is shortened.

use ash::vk;

use super::{FrameUniforms, SlicePlan, SliceView};
use crate::error::Result;
use crate::model::{Compositing, Gradients, Method, ShadingModel};
use crate::render::bindings::{forward_derived_updates, Derived, SharedBindings};
use crate::render::blend;
use crate::render::composite::{cmd_enter_target, Accumulation};
use crate::render::geometry::RenderGeometry;
use crate::render::offscreen::{end_pass, PassMarks};
use crate::render::renderer::{
    FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::render::Classify;
use crate::target::{RenderTarget, TargetFormat};
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::context::IdleOnDrop;
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering, Load};
use crate::vulkan::{Access, Context, Sampler};

/// Binding of the MIP/MinIP intermediate image, read by the resolve pass.
const EXTREMUM_BINDING: u32 = 3;

/// Where the slices blend.
enum Blending {
    /// Straight onto the host's target.
    Direct,
    /// Into an accumulation image, then composited.
    Accumulated(Accumulation),
    /// The extremum of `s` into an intermediate, then resolved over the target.
    Extremum {
        intermediate: RenderTarget,
        _sampler: Sampler,
        resolve: Pipeline,
    },
}

/// The view-aligned slicer for one volume, transfer table, compositing mode and target.
pub struct Slice3d {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    _idle: IdleOnDrop,
    ctx: Context,
    compositing: Compositing,
    target: TargetDesc,
    bindings: SharedBindings,
    slices: Pipeline,
    blending: Blending,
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
        let is_extremum = compositing.is_extremum();
        classify.check(compositing)?;
        // Shading applies to emission; MIP/MinIP and x-ray have no colour to shade.
        let shading = shading.filter(|_| compositing.is_emission_absorption());
        let gradients = shading.map(|(_, g)| g);
        let own: &[(u32, BindingKind)] = if is_extremum {
            &[(EXTREMUM_BINDING, BindingKind::Sampled)]
        } else {
            &[]
        };
        let bindings = SharedBindings::new(
            ctx,
            (volume, transfer),
            FrameUniforms::BYTES,
            Derived {
                gradients,
                classify,
            },
            own,
            (target.frames_in_flight, "slice3d"),
        )?;
        let layouts = [bindings.layout()];
        let constants = bindings.fragment_constants(0);
        let graphics = |vertex_shader, fragment_shader, topology, format, blend| {
            let formats = [format];
            Pipeline::graphics(
                ctx,
                &GraphicsDesc {
                    topology,
                    fragment_constants: &constants,
                    ..GraphicsDesc::new(vertex_shader, fragment_shader, &layouts, &formats, blend)
                },
            )
        };
        let direct = matches!(compositing, Compositing::Over | Compositing::XRay)
            && framebuffer.vk() == target.color_format;
        let blending = if is_extremum {
            let intermediate =
                RenderTarget::new(ctx, target.extent.width, target.extent.height, framebuffer)?;
            let sampler = Sampler::nearest_clamp(ctx, "slice3d extremum sampler")?;
            bindings.write_image(
                EXTREMUM_BINDING,
                intermediate.image().view(),
                sampler.raw(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
            let resolve = graphics(
                "common/fullscreen.vert",
                "slicing/resolve_extremum.frag",
                vk::PrimitiveTopology::TRIANGLE_LIST,
                target.color_format,
                blend::over(),
            )?;
            Blending::Extremum {
                intermediate,
                _sampler: sampler,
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
                "slice3d",
            )?)
        };
        let slice_blend = match compositing {
            Compositing::Under => blend::under(),
            Compositing::Over => blend::over(),
            Compositing::XRay => blend::attenuate(),
            Compositing::Mip => blend::extremum(vk::BlendOp::MAX),
            Compositing::MinIp => blend::extremum(vk::BlendOp::MIN),
        };
        let fragment = match (is_extremum, gradients) {
            (true, _) => "slicing/slice.frag#scalar",
            (false, None) => "slicing/slice.frag#emission",
            (false, Some(Gradients::OnTheFly)) => "slicing/slice.frag#emission_shaded",
            (false, Some(Gradients::Precomputed)) => "slicing/slice.frag#emission_shaded_gradients",
        };
        let slice_format = match blending {
            Blending::Direct => target.color_format,
            _ => framebuffer.vk(),
        };
        let slices = graphics(
            "slicing/slice.vert#view",
            fragment,
            vk::PrimitiveTopology::TRIANGLE_FAN,
            slice_format,
            slice_blend,
        )?;
        Ok(Self {
            _idle: IdleOnDrop(ctx.clone()),
            ctx: ctx.clone(),
            compositing,
            target: *target,
            bindings,
            slices,
            blending,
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
        self.compositing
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
        let coverage = match self.compositing {
            Compositing::MinIp => 0,
            _ => 1,
        };
        let back_to_front = u32::from(self.compositing == Compositing::Over);
        let mut uniforms = FrameUniforms::new(
            &self.geometry,
            &view,
            (view.rays.axis(), plan),
            self.shading.as_ref(),
            self.target.depth_uniform(),
        );
        uniforms.counts = [plan.count, back_to_front, coverage, 0];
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
        let device = self.ctx.device();
        let extent = target.extent;
        // SAFETY: upheld by the caller; the intermediate images are this slicer's own.
        unsafe {
            cmd_enter_target(device, cmd, target);
            let slices = |view: vk::ImageView, load: Load| {
                cmd_begin_rendering(device, cmd, extent, &[(view, load)], None);
                self.slices.bind(cmd, &sets);
                device.cmd_draw(cmd, 6, plan.count, 0, 0);
                device.cmd_end_rendering(cmd);
                end_pass(marks, cmd, "slices");
            };
            match &self.blending {
                Blending::Direct => slices(target.view, Load::Keep),
                Blending::Accumulated(accumulation) => {
                    accumulation.cmd_begin(device, cmd);
                    slices(accumulation.view(), Load::Clear([0.0; 4]));
                    accumulation.cmd_composite(device, cmd, target);
                    end_pass(marks, cmd, "composite");
                }
                Blending::Extremum {
                    intermediate,
                    resolve,
                    ..
                } => {
                    let image = intermediate.image().raw();
                    let clear = if self.compositing == Compositing::MinIp {
                        [1.0; 4]
                    } else {
                        [0.0; 4]
                    };
                    cmd_image_barriers(
                        device,
                        cmd,
                        &[image_barrier(
                            image,
                            Access::Reused,
                            Access::ColorAttachment,
                        )],
                    );
                    slices(intermediate.image().view(), Load::Clear(clear));
                    cmd_image_barriers(
                        device,
                        cmd,
                        &[image_barrier(
                            image,
                            Access::ColorAttachment,
                            Access::FragmentSampled,
                        )],
                    );
                    cmd_begin_rendering(device, cmd, extent, &[(target.view, Load::Keep)], None);
                    resolve.bind(cmd, &sets);
                    device.cmd_draw(cmd, 3, 1, 0, 0);
                    device.cmd_end_rendering(cmd);
                    end_pass(marks, cmd, "resolve");
                }
            }
        }
        Ok(())
    }
}

//! View-aligned 3D-texture slicing (`method = "slice3d"`).
//!
//! Planes perpendicular to the view direction, `step` apart (or `slices` across the box's depth
//! range), drawn in visibility order with one instanced draw: the vertex shader intersects each
//! plane with the box (`shaders/slicing/slice.vert`), so no slice geometry exists on the CPU.
//! The fragment shader classifies after interpolation and corrects opacity for the ray length
//! its sample stands for; fixed-function blending composites:
//! - `under`: front to back, then the background blended under;
//! - `over`: back to front into a target cleared to the background;
//! - `xray`: attenuation of the background, in any order;
//! - `mip` / `minip`: the extremum of `s` with `VK_BLEND_OP_MAX` / `MIN` into an intermediate
//!   target of the same format, then a resolve pass that classifies it.

use ash::vk;

use super::{FrameUniforms, SlicePlan};
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, Method, ShadingModel};
use crate::render::bindings::SharedBindings;
use crate::render::blend;
use crate::render::geometry::RenderGeometry;
use crate::render::offscreen::{end_pass, PassMarks};
use crate::render::renderer::{FramePlan, FrameSettings, Renderer, TargetView};
use crate::target::{RenderTarget, TargetFormat};
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering, Load};
use crate::vulkan::{Access, Context, Sampler};

/// Binding of the MIP/MinIP intermediate target, read by the resolve pass.
const EXTREMUM_BINDING: u32 = 3;

/// The view-aligned slicer for one volume, transfer table, compositing mode and target format.
pub struct Slice3d {
    ctx: Context,
    compositing: Compositing,
    format: TargetFormat,
    bindings: SharedBindings,
    slices: Pipeline,
    background: Option<Pipeline>,
    resolve: Option<Pipeline>,
    extremum: Option<(RenderTarget, Sampler)>,
    shading: Option<ShadingModel>,
    geometry: RenderGeometry,
    background_color: [f32; 3],
    plan: Option<SlicePlan>,
}

impl Slice3d {
    /// Builds what `compositing` needs, and nothing else: the background pass only for
    /// `under`, the intermediate target and resolve pass only for `mip` / `minip`.
    pub fn new(
        ctx: &Context,
        volume: &VolumeTexture,
        transfer: &TransferTexture,
        compositing: Compositing,
        format: TargetFormat,
        extent: vk::Extent2D,
        shading: Option<(ShadingModel, Gradients)>,
    ) -> Result<Self> {
        let is_extremum = compositing.is_extremum();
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
            gradients,
            own,
            "slice3d",
        )?;
        let layouts = [bindings.set.layout()];
        let graphics = |vertex_shader, fragment_shader, topology, blend| {
            let formats = [format.vk()];
            Pipeline::graphics(
                ctx,
                &GraphicsDesc {
                    topology,
                    ..GraphicsDesc::new(vertex_shader, fragment_shader, &layouts, &formats, blend)
                },
            )
        };
        let fan = vk::PrimitiveTopology::TRIANGLE_FAN;
        let list = vk::PrimitiveTopology::TRIANGLE_LIST;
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
        let slices = graphics("slicing/slice.vert#view", fragment, fan, slice_blend)?;
        let background = (compositing == Compositing::Under)
            .then(|| {
                graphics(
                    "common/fullscreen.vert",
                    "slicing/background.frag",
                    list,
                    blend::background_under(),
                )
            })
            .transpose()?;
        let (resolve, extremum) = if is_extremum {
            let target = RenderTarget::new(ctx, extent.width, extent.height, format)?;
            let sampler = Sampler::nearest_clamp(ctx, "slice3d extremum sampler")?;
            bindings.set.write_image(
                EXTREMUM_BINDING,
                target.image().view(),
                sampler.raw(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
            let resolve = graphics(
                "common/fullscreen.vert",
                "slicing/resolve_extremum.frag",
                list,
                blend::replace(),
            )?;
            (Some(resolve), Some((target, sampler)))
        } else {
            (None, None)
        };
        Ok(Self {
            ctx: ctx.clone(),
            compositing,
            format,
            bindings,
            slices,
            background,
            resolve,
            extremum,
            shading: shading.map(|(m, _)| m),
            geometry: RenderGeometry::new(volume, transfer),
            plan: None,
            background_color: [0.0; 3],
        })
    }

    /// The last prepared frame's slices.
    pub fn plan(&self) -> Option<SlicePlan> {
        self.plan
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

    fn format(&self) -> TargetFormat {
        self.format
    }

    /// Computes the frame's slice plan and writes its uniforms.
    fn prepare(&mut self, frame: &FrameSettings) -> Result<FramePlan> {
        let camera = &frame.camera;
        camera.validate()?;
        let forward = camera.frame().forward;
        let plan = SlicePlan::along(
            forward,
            camera.eye,
            self.geometry.half_extent,
            frame.sampling,
            true,
        )?;
        let coverage = match self.compositing {
            Compositing::MinIp => 0,
            _ => 1,
        };
        let back_to_front = u32::from(self.compositing == Compositing::Over);
        let mut uniforms = FrameUniforms::new(
            &self.geometry,
            camera,
            (forward, plan),
            frame.background,
            self.shading.as_ref(),
        );
        uniforms.counts = [plan.count, back_to_front, coverage, 0];
        self.bindings.uniforms.write(&uniforms.to_bytes())?;
        self.plan = Some(plan);
        self.background_color = frame.background.map(|c| c as f32);
        Ok(FramePlan {
            slices: Some(plan.count),
            passes: None,
        })
    }

    /// Clears `target` and slices into it (MIP/MinIP: into the intermediate, then resolves
    /// into `target`).
    unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()> {
        let plan = self
            .plan
            .ok_or_else(|| Error::invalid("Slice3d::prepare was not called"))?;
        let device = self.ctx.device();
        let bg = self.background_color;
        let sets = [self.bindings.set.raw()];
        let extent = target.extent;
        match (&self.extremum, &self.resolve) {
            (Some((intermediate, _)), Some(resolve)) => {
                let clear = if self.compositing == Compositing::MinIp {
                    [1.0; 4]
                } else {
                    [0.0; 4]
                };
                let image = intermediate.image().raw();
                // SAFETY: upheld by the caller; the intermediate is this slicer's own.
                unsafe {
                    cmd_image_barriers(
                        device,
                        cmd,
                        &[image_barrier(
                            image,
                            Access::Reused,
                            Access::ColorAttachment,
                        )],
                    );
                    cmd_begin_rendering(
                        device,
                        cmd,
                        extent,
                        &[(intermediate.image().view(), Load::Clear(clear))],
                        None,
                    );
                    self.slices.bind(cmd, &sets);
                    device.cmd_draw(cmd, 6, plan.count, 0, 0);
                    device.cmd_end_rendering(cmd);
                    end_pass(marks, cmd, "slices");
                    cmd_image_barriers(
                        device,
                        cmd,
                        &[image_barrier(
                            image,
                            Access::ColorAttachment,
                            Access::FragmentSampled,
                        )],
                    );
                    cmd_begin_rendering(
                        device,
                        cmd,
                        extent,
                        &[(target.view, Load::DontCare)],
                        None,
                    );
                    resolve.bind(cmd, &sets);
                    device.cmd_draw(cmd, 3, 1, 0, 0);
                    device.cmd_end_rendering(cmd);
                    end_pass(marks, cmd, "resolve");
                }
            }
            _ => {
                let clear = match self.compositing {
                    Compositing::Under => [0.0; 4],
                    _ => [bg[0], bg[1], bg[2], 0.0],
                };
                // SAFETY: upheld by the caller.
                unsafe {
                    cmd_begin_rendering(
                        device,
                        cmd,
                        extent,
                        &[(target.view, Load::Clear(clear))],
                        None,
                    );
                    self.slices.bind(cmd, &sets);
                    device.cmd_draw(cmd, 6, plan.count, 0, 0);
                    if let Some(background) = &self.background {
                        background.bind(cmd, &sets);
                        device.cmd_draw(cmd, 3, 1, 0, 0);
                    }
                    device.cmd_end_rendering(cmd);
                    end_pass(marks, cmd, "slices");
                }
            }
        }
        Ok(())
    }
}

//! Half-angle slicing (`method = "halfangle"`): volumetric shadows in two passes with separate
//! eye and light framebuffers (Kniss et al. 2003), approximating docs/MODEL.md §6.
//!
//! Slices are perpendicular to the half-angle vector between the view direction and the
//! light's direction (between the light's and the negated view direction when the two point
//! towards each other; the eye then composites back to front, `over`, instead of front to
//! back, `under`). They are drawn in the order the light meets them; for each slice:
//! 1. the eye pass draws it into the eye buffer, its fragment shader reading the light
//!    buffer (projected with the light's view) for the light that reached the slice;
//! 2. the light pass draws it from the light's view into the light buffer, blending
//!    attenuation only.
//!
//! A pass never samples the image it renders to: the light buffer is read by eye passes and
//! written by light passes, with a synchronization2 barrier (and layout change) between every
//! pair. The light buffer is RGBA16F, cleared to the light's colour, at a resolution of its
//! own (default the eye's). Slice polygons come from the same vertex-shader box-plane
//! intersection as view-aligned slicing, and opacity is corrected for the actual sampling
//! distance along the eye's rays and along the light's rays.

use ash::vk;
use glam::DVec3;

use super::{
    refuse_oblique_rays, smallest_cosine_meeting_the_box, FrameUniforms, SlicePlan, SliceView,
};
use crate::camera::{Camera, Projection};
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, Method, ShadingModel, ShadowLight};
use crate::render::bindings::{forward_derived_updates, Derived, Pass, SharedBindings};
use crate::render::blend;
use crate::render::composite::{cmd_enter_target, Accumulation};
use crate::render::geometry::RenderGeometry;
use crate::render::renderer::{
    camera_reach, FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::render::renderer::{end_pass, PassMarks, Recording};
use crate::render::Classify;
use crate::target::TargetFormat;
use crate::transfer::texture::TransferTexture;
use crate::view::View;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{cmd_image_barrier, cmd_image_barriers, image_barrier};
use crate::vulkan::context::FrameSlots;
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering, Load};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler};

const LIGHT_FORMAT: vk::Format = vk::Format::R16G16B16A16_SFLOAT;
/// Binding of the light buffer, read by the eye passes.
pub(super) const LIGHT_BINDING: u32 = 5;

/// The eye's compositing order for one frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EyeOrder {
    /// Light behind the viewer: front to back.
    Under,
    /// Light facing the viewer: back to front.
    Over,
}

/// Where one frame's slices lie and in which order the eye composites them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfAnglePlan {
    pub slices: SlicePlan,
    /// The slicing axis (unit), the half-angle vector.
    pub axis: DVec3,
    pub order: EyeOrder,
}

/// The half-angle vector and eye order for view direction `view` and light direction `light`
/// (from the light into the scene), both unit.
pub fn half_angle(view: DVec3, light: DVec3) -> (DVec3, EyeOrder) {
    if view.dot(light) >= 0.0 {
        ((view + light).normalize_or(light), EyeOrder::Under)
    } else {
        ((light - view).normalize_or(light), EyeOrder::Over)
    }
}

/// The light's orthographic view of a box of half-extent `half`, `extent` pixels.
pub fn light_camera(light: DVec3, half: DVec3, extent: vk::Extent2D) -> Camera {
    let radius = half.length();
    let up = if light.cross(DVec3::Y).length() > 1e-3 {
        DVec3::Y
    } else {
        DVec3::Z
    };
    let aspect = f64::from(extent.width) / f64::from(extent.height.max(1));
    Camera {
        eye: -light * (2.0 * radius + 1.0),
        target: DVec3::ZERO,
        up,
        // Cover the box's bounding sphere in the shorter direction, with a margin.
        projection: Projection::Orthographic {
            height: 2.1 * radius / aspect.min(1.0),
        },
        width: extent.width,
        height: extent.height,
    }
}

/// The half-angle slicer for one volume, transfer table, light and target.
pub struct HalfAngle {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    /// Declares frames complete and notes those recorded (`vulkan::retire`).
    slots: FrameSlots,
    ctx: Context,
    target: TargetDesc,
    light: ShadowLight,
    shading: Option<ShadingModel>,
    bindings: SharedBindings,
    eye_under: Pipeline,
    eye_over: Pipeline,
    light_pass: Pipeline,
    /// The eye buffer, composited over the target once every slice is in.
    eye: Accumulation,
    light_buffer: Image,
    light_extent: vk::Extent2D,
    _light_sampler: Sampler,
    geometry: RenderGeometry,
    plans: FramePlans<HalfAnglePlan>,
}

impl HalfAngle {
    /// The eye buffer has the `framebuffer` format, the light buffer (RGBA16F)
    /// `light_extent`'s size.
    pub fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        framebuffer: TargetFormat,
        target: &TargetDesc,
        shading: Option<(ShadingModel, Gradients)>,
        (light, light_extent): (ShadowLight, vk::Extent2D),
        classify: Classify,
    ) -> Result<Self> {
        target.validate(ctx)?;
        if let Classify::PreIntegrated { .. } = classify {
            return Err(Error::invalid(
                "halfangle does not pre-integrate yet: classify post or pre",
            ));
        }
        TargetDesc {
            extent: light_extent,
            ..*target
        }
        .validate(ctx)
        .map_err(|e| Error::invalid(format!("the light buffer: {e}")))?;
        let needed = vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND
            | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR;
        if !ctx.format_features(LIGHT_FORMAT).contains(needed) {
            return Err(Error::FormatUnsupported {
                format: LIGHT_FORMAT,
                feature: "blending and linear filtering for the light buffer",
            });
        }
        let light_buffer = Image::new(
            ctx,
            ImageDesc::new_2d(LIGHT_FORMAT, [light_extent.width, light_extent.height])
                .usage(vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED)
                .role(Role::LightBuffer),
            "light buffer",
        )?;
        let gradients = shading.map(|(_, g)| g);
        let bindings = SharedBindings::new::<FrameUniforms>(
            ctx,
            (volume, transfer),
            Derived {
                gradients,
                classify,
            },
            &[(LIGHT_BINDING, BindingKind::Sampled)],
            (target.frames_in_flight, "halfangle"),
        )?;
        let light_sampler = Sampler::linear_clamp(ctx, "light buffer sampler")?;
        bindings.write_image(
            LIGHT_BINDING,
            light_buffer.view(),
            light_sampler.raw(),
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        let eye_fragment = match gradients {
            None => "slicing/slice.frag#shadowed",
            Some(Gradients::OnTheFly) => "slicing/slice.frag#shadowed_shaded",
            Some(Gradients::Precomputed) => "slicing/slice.frag#shadowed_shaded_gradients",
        };
        let layouts = [bindings.layout()];
        let eye_formats = [framebuffer.vk()];
        let light_formats = [LIGHT_FORMAT];
        let constants = bindings.fragment_constants(Compositing::Over, target, Pass::Intermediate);
        let fan = |vertex, fragment, formats, blend| {
            Pipeline::graphics(
                ctx,
                &GraphicsDesc {
                    topology: vk::PrimitiveTopology::TRIANGLE_FAN,
                    fragment_constants: &constants,
                    ..GraphicsDesc::new(vertex, fragment, &layouts, formats, blend)
                },
            )
        };
        let view = "slicing/slice.vert#view";
        Ok(Self {
            slots: FrameSlots::new(ctx),
            ctx: ctx.clone(),
            target: *target,
            light,
            shading: shading.map(|(m, _)| m),
            eye_under: fan(view, eye_fragment, &eye_formats, blend::under())?,
            eye_over: fan(view, eye_fragment, &eye_formats, blend::over())?,
            light_pass: fan(
                "slicing/slice.vert#light",
                "slicing/slice.frag#light",
                &light_formats,
                blend::attenuate(),
            )?,
            eye: Accumulation::new(
                ctx,
                framebuffer,
                target,
                Compositing::Under,
                "halfangle eye",
            )?,
            bindings,
            light_buffer,
            light_extent,
            _light_sampler: light_sampler,
            geometry: RenderGeometry::new(volume, transfer),
            plans: FramePlans::new(target, "HalfAngle"),
        })
    }

    /// Frame `frame_index`'s slices, axis and eye order, once prepared.
    pub fn plan(&self, frame_index: usize) -> Option<HalfAnglePlan> {
        self.plans.get(frame_index)
    }

    /// The light buffer's size.
    pub fn light_extent(&self) -> vk::Extent2D {
        self.light_extent
    }
}

impl Renderer for HalfAngle {
    fn method(&self) -> Method {
        Method::HalfAngle
    }

    fn target(&self) -> &TargetDesc {
        &self.target
    }

    forward_derived_updates!();

    /// Chooses the half-angle axis and order, plans the slices (all of the box: slices behind
    /// the eye still shadow those in front) and writes the frame's uniforms.
    unsafe fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan> {
        // SAFETY: the caller's promise: the slot's previous submission completed.
        unsafe { self.slots.completed(frame_index) };
        let view = SliceView::new(&frame.view, self.target.extent)?;
        let half = self.geometry.half_extent;
        let light = self.light.light_dir;
        let (axis, order) = half_angle(view.rays.axis(), light);
        // The eye meets the slices along the axis (under) or against it (over): its rays must
        // too, and not nearly parallel to them (from inside at 90° with a light from the
        // side, some ran against the slices' order).
        let towards_eye = match order {
            EyeOrder::Under => axis,
            EyeOrder::Over => -axis,
        };
        refuse_oblique_rays(
            "halfangle",
            smallest_cosine_meeting_the_box(&view.rays, half, towards_eye),
            "its slices' axis (half-way between the view direction and the light's)",
            "narrow camera.fov_y, or bring shadow.light_dir nearer the view direction or its reverse",
        )?;
        let slices = SlicePlan::along(axis, view.rays.eye, half, frame.sampling, false)?;
        let mut uniforms = FrameUniforms::new(
            &self.geometry,
            &view,
            (axis, slices),
            self.shading.as_ref(),
            self.target.depth_uniform(),
        );
        let light_camera = light_camera(light, half, self.light_extent);
        let light_view = SliceView::new(
            &View::of_camera(&light_camera, camera_reach(&light_camera)),
            self.light_extent,
        )?;
        let light_view_uniforms =
            FrameUniforms::new(&self.geometry, &light_view, (axis, slices), None, [0.0; 4]);
        // The proxy margin must cover both views' sub-pixel snapping.
        uniforms.background[3] = uniforms.background[3].max(light_view_uniforms.background[3]);
        uniforms.light_clip_from_world = light_view_uniforms.clip_from_world;
        uniforms.light_dir = [light.x as f32, light.y as f32, light.z as f32, 0.0];
        let c = self.light.color;
        uniforms.light_color = [
            c.x as f32,
            c.y as f32,
            c.z as f32,
            self.light.ambient as f32,
        ];
        self.bindings.write_uniforms(frame_index, &uniforms)?;
        self.plans.set(
            frame_index,
            HalfAnglePlan {
                slices,
                axis,
                order,
            },
        )?;
        Ok(FramePlan {
            slices: Some(slices.count),
            passes: None,
        })
    }

    /// Slice by slice, draws the eye pass into the eye buffer and the light pass into the light
    /// buffer, then composites the eye buffer over `target`.
    unsafe fn cmd_record(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        (target, marks): (&TargetView, Option<&PassMarks>),
        recording: Recording,
    ) -> Result<()> {
        let plan = self
            .plans
            .for_recording(frame_index, (&self.target, target), recording)?;
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            if recording.before_last_pass() {
                self.cmd_slices(cmd, (frame_index, plan), target, marks)?;
                self.eye.cmd_finish(device, cmd);
            }
            recording.cmd_last_pass(device, cmd, target, (marks, "composite"), || {
                self.eye.cmd_draw_composite(device, cmd, target)
            });
        }
        Ok(())
    }

    /// A new eye buffer of `extent`; the light buffer keeps its own size.
    fn resize(&mut self, extent: vk::Extent2D) -> Result<()> {
        let target = self.target.resized(&self.ctx, extent)?;
        self.eye.resize(&self.ctx, extent)?;
        self.target = target;
        self.plans.clear();
        Ok(())
    }
}

impl HalfAngle {
    /// Everything but the composite: what follows a replaced table, the
    /// frame's bindings, then slice by slice the eye pass into the eye buffer and the light
    /// pass into the light buffer.
    ///
    /// # Safety
    /// As [`Renderer::cmd_draw`].
    unsafe fn cmd_slices(
        &self,
        cmd: vk::CommandBuffer,
        (frame_index, plan): (usize, HalfAnglePlan),
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<()> {
        // SAFETY: as this call's: outside a rendering scope, after the table's update.
        let sets = [unsafe {
            self.bindings
                .cmd_enter_frame(cmd, frame_index, target, (&self.slots, self))
        }?];
        let device = self.ctx.device();
        let extent = self.target.extent;
        let (eye_image, eye_view) = (self.eye.image(), self.eye.view());
        let light = self.light_buffer.raw();
        let c = self.light.color;
        let light_clear = [c.x as f32, c.y as f32, c.z as f32, 0.0];
        let eye_pipeline = match plan.order {
            EyeOrder::Under => &self.eye_under,
            EyeOrder::Over => &self.eye_over,
        };
        // SAFETY: upheld by the caller; the eye and light buffers are this slicer's own.
        unsafe {
            cmd_enter_target(device, cmd, target);
            self.eye.cmd_begin(device, cmd);
            cmd_image_barrier(
                device,
                cmd,
                light,
                (Access::Reused, Access::ColorAttachment),
            );
            cmd_begin_rendering(
                device,
                cmd,
                self.light_extent,
                &[(self.light_buffer.view(), Load::Clear(light_clear))],
                None,
            );
            device.cmd_end_rendering(cmd);
            cmd_image_barrier(
                device,
                cmd,
                light,
                (Access::ColorAttachment, Access::FragmentSampled),
            );
            cmd_begin_rendering(
                device,
                cmd,
                extent,
                &[(eye_view, Load::Clear([0.0; 4]))],
                None,
            );
            for slice in 0..plan.slices.count {
                if slice > 0 {
                    cmd_begin_rendering(device, cmd, extent, &[(eye_view, Load::Keep)], None);
                }
                eye_pipeline.bind(cmd, &sets);
                device.cmd_draw(cmd, 6, 1, 0, slice);
                device.cmd_end_rendering(cmd);
                end_pass(marks, cmd, "eye");
                cmd_image_barrier(
                    device,
                    cmd,
                    light,
                    (Access::FragmentSampled, Access::ColorAttachment),
                );
                cmd_begin_rendering(
                    device,
                    cmd,
                    self.light_extent,
                    &[(self.light_buffer.view(), Load::Keep)],
                    None,
                );
                self.light_pass.bind(cmd, &sets);
                device.cmd_draw(cmd, 6, 1, 0, slice);
                device.cmd_end_rendering(cmd);
                end_pass(marks, cmd, "light");
                cmd_image_barriers(
                    device,
                    cmd,
                    &[
                        image_barrier(light, Access::ColorAttachment, Access::FragmentSampled),
                        image_barrier(eye_image, Access::ColorAttachment, Access::ColorAttachment),
                    ],
                );
            }
            if plan.slices.count == 0 {
                device.cmd_end_rendering(cmd);
            }
        }
        Ok(())
    }
}

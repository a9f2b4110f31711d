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
use glam::DVec3;

use super::blend;
use crate::camera::{box_corners, Camera, Projection};
use crate::error::{Error, Result};
use crate::reference::Compositing;
use crate::target::{RenderTarget, TargetFormat};
use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::pipeline::{cmd_set_viewport, GraphicsDesc, Pipeline};
use crate::vulkan::{Access, Buffer, BufferDesc, Context, Sampler};

/// The most slices one draw makes; more is a mistake in the scene rather than a request.
pub const MAX_SLICES: u32 = 1 << 20;

/// How densely to slice.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SliceSpacing {
    /// Distance between planes in box units.
    Step(f64),
    /// Number of planes across the box's depth range (as seen from the camera).
    Count(u32),
}

/// Where the slices of one frame lie: depth of the first plane from the eye along the view
/// direction, spacing, and count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlicePlan {
    pub first_depth: f64,
    pub spacing: f64,
    pub count: u32,
}

impl SlicePlan {
    /// Planes centred in slabs that tile the box's depth range in front of the eye.
    pub fn new(camera: &Camera, half: DVec3, spacing: SliceSpacing) -> Result<Self> {
        let forward = camera.frame().forward;
        let depths = box_corners(half).map(|c| (c - camera.eye).dot(forward));
        let nearest = depths
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .max(0.0);
        let farthest = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let range = farthest - nearest;
        if range <= 0.0 {
            return Ok(Self {
                first_depth: nearest,
                spacing: 1.0,
                count: 0,
            });
        }
        let (step, count) = match spacing {
            SliceSpacing::Step(step) if step.is_finite() && step > 0.0 => {
                let count = (range / step).ceil();
                (step, count)
            }
            SliceSpacing::Count(count) if count > 0 => (range / f64::from(count), f64::from(count)),
            _ => {
                return Err(Error::invalid(format!(
                    "slice spacing {spacing:?} must be a positive step or count"
                )))
            }
        };
        if count > f64::from(MAX_SLICES) {
            return Err(Error::invalid(format!(
                "{count} slices exceed the limit of {MAX_SLICES}; use a larger step"
            )));
        }
        Ok(Self {
            first_depth: nearest + 0.5 * step,
            spacing: step,
            count: count as u32,
        })
    }
}

/// A twentieth of the largest pixel footprint on the box: far more than rasterisation's
/// sub-pixel snapping, far less than a pixel.
fn proxy_margin(camera: &Camera, half: DVec3) -> f64 {
    let (_, far) = camera.depth_range(half);
    let view_height = match camera.projection {
        Projection::Perspective { fov_y } => 2.0 * far * (fov_y.to_radians() * 0.5).tan(),
        Projection::Orthographic { height } => height,
    };
    0.05 * view_height / f64::from(camera.height.max(1))
}

/// The uniform block of `shaders/common/frame.glsl` (std140, 160 bytes).
#[derive(Clone, Copy, Debug, Default)]
struct FrameUniforms {
    clip_from_world: [f32; 16],
    eye: [f32; 4],
    forward: [f32; 4],
    half_extent: [f32; 4],
    background: [f32; 4],
    params: [f32; 4],
    counts: [u32; 4],
}

impl FrameUniforms {
    const BYTES: u64 = 160;

    fn to_bytes(self) -> Vec<u8> {
        let floats = self
            .clip_from_world
            .iter()
            .chain(&self.eye)
            .chain(&self.forward)
            .chain(&self.half_extent)
            .chain(&self.background)
            .chain(&self.params)
            .flat_map(|v| v.to_le_bytes());
        floats
            .chain(self.counts.iter().flat_map(|v| v.to_le_bytes()))
            .collect()
    }
}

/// What one frame looks like.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameSettings {
    pub camera: Camera,
    pub spacing: SliceSpacing,
    pub background: [f64; 3],
}

/// The view-aligned slicer for one volume, transfer table, compositing mode and target format.
pub struct Slice3d {
    ctx: Context,
    compositing: Compositing,
    format: TargetFormat,
    set: DescriptorSet,
    uniforms: Buffer,
    slices: Pipeline,
    background: Option<Pipeline>,
    resolve: Option<Pipeline>,
    extremum: Option<(RenderTarget, Sampler)>,
    background_color: [f32; 3],
    half_extent: DVec3,
    scalar_mapping: [f32; 2],
    table_size: u32,
    opacity_unit: f64,
    plan: Option<SlicePlan>,
}

impl Slice3d {
    /// Builds what `compositing` needs, and nothing else: the background pass only for
    /// `under`, the intermediate target and resolve pass only for `mip` / `minip`.
    pub fn new(
        ctx: &Context,
        volume: &VolumeTexture,
        transfer: &TransferTexture,
        half_extent: DVec3,
        compositing: Compositing,
        format: TargetFormat,
        extent: vk::Extent2D,
    ) -> Result<Self> {
        let is_extremum = matches!(compositing, Compositing::Mip | Compositing::MinIp);
        let mut bindings = vec![
            BindingKind::Uniform,
            BindingKind::Sampled,
            BindingKind::Sampled,
        ];
        if is_extremum {
            bindings.push(BindingKind::Sampled);
        }
        let set = DescriptorSet::new(
            ctx,
            &bindings,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            "slice3d",
        )?;
        let uniforms = Buffer::new(
            ctx,
            BufferDesc::upload(FrameUniforms::BYTES, vk::BufferUsageFlags::UNIFORM_BUFFER),
            "slice3d frame uniforms",
        )?;
        set.write_buffer(0, &uniforms);
        set.write_image(
            1,
            volume.image().view(),
            volume.sampler().raw(),
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        set.write_image(
            2,
            transfer.image().view(),
            transfer.sampler().raw(),
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        let layouts = [set.layout()];
        let graphics = |vertex_shader, fragment_shader, topology, color_format, blend| {
            Pipeline::graphics(
                ctx,
                &GraphicsDesc {
                    vertex_shader,
                    fragment_shader,
                    set_layouts: &layouts,
                    push_constant_bytes: 0,
                    topology,
                    color_format,
                    blend,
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
        let fragment = if is_extremum {
            "slicing/slice.frag#scalar"
        } else {
            "slicing/slice.frag#emission"
        };
        let slices = graphics(
            "slicing/slice.vert",
            fragment,
            fan,
            format.vk(),
            slice_blend,
        )?;
        let background = (compositing == Compositing::Under)
            .then(|| {
                graphics(
                    "common/fullscreen.vert",
                    "slicing/background.frag",
                    list,
                    format.vk(),
                    blend::background_under(),
                )
            })
            .transpose()?;
        let (resolve, extremum) = if is_extremum {
            let target = RenderTarget::new(ctx, extent.width, extent.height, format)?;
            let sampler = Sampler::nearest_clamp(ctx, "slice3d extremum sampler")?;
            set.write_image(
                3,
                target.image().view(),
                sampler.raw(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            );
            let resolve = graphics(
                "common/fullscreen.vert",
                "slicing/resolve_extremum.frag",
                list,
                format.vk(),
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
            set,
            uniforms,
            slices,
            background,
            resolve,
            extremum,
            half_extent,
            scalar_mapping: volume.scalar_mapping(),
            table_size: transfer.size(),
            opacity_unit: transfer.opacity_unit(),
            plan: None,
            background_color: [0.0; 3],
        })
    }

    /// Computes the frame's slice plan and writes its uniforms. Call before recording, while
    /// no earlier frame of this slicer is pending on the GPU.
    pub fn prepare(&mut self, settings: &FrameSettings) -> Result<SlicePlan> {
        let camera = &settings.camera;
        camera.validate()?;
        let plan = SlicePlan::new(camera, self.half_extent, settings.spacing)?;
        let frame = camera.frame();
        let f = frame.forward;
        let perspective = if camera.is_orthographic() { 0.0 } else { 1.0 };
        let [bg_r, bg_g, bg_b] = settings.background.map(|c| c as f32);
        let coverage = match self.compositing {
            Compositing::MinIp => 0,
            _ => 1,
        };
        let back_to_front = u32::from(self.compositing == Compositing::Over);
        let h = self.half_extent.as_vec3();
        let uniforms = FrameUniforms {
            clip_from_world: camera.clip_from_world(self.half_extent).to_cols_array(),
            eye: [
                camera.eye.x as f32,
                camera.eye.y as f32,
                camera.eye.z as f32,
                perspective,
            ],
            forward: [f.x as f32, f.y as f32, f.z as f32, plan.spacing as f32],
            half_extent: [h.x, h.y, h.z, plan.first_depth as f32],
            background: [
                bg_r,
                bg_g,
                bg_b,
                proxy_margin(camera, self.half_extent) as f32,
            ],
            params: [
                self.scalar_mapping[0],
                self.scalar_mapping[1],
                (1.0 / self.opacity_unit) as f32,
                self.table_size as f32,
            ],
            counts: [plan.count, back_to_front, coverage, 0],
        };
        self.uniforms.write(&uniforms.to_bytes())?;
        self.plan = Some(plan);
        self.background_color = [bg_r, bg_g, bg_b];
        Ok(plan)
    }

    /// Records the frame into `cmd`, rendering into `target` (a view of an image of this
    /// slicer's format and `extent`), which must be in `COLOR_ATTACHMENT_OPTIMAL` and is
    /// cleared. Leaves it in `COLOR_ATTACHMENT_OPTIMAL`.
    ///
    /// # Safety
    /// `cmd` must be recording on this slicer's device, outside a rendering scope; the volume and
    /// transfer table this slicer was made with must still be alive and in `ShaderSampled`.
    pub unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        target: vk::ImageView,
        extent: vk::Extent2D,
    ) -> Result<()> {
        let plan = self
            .plan
            .ok_or_else(|| Error::invalid("Slice3d::prepare was not called"))?;
        let device = self.ctx.device();
        let bg = self.background_color;
        let sets = [self.set.raw()];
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
                            Access::Nothing,
                            Access::ColorAttachment,
                        )],
                    );
                    self.begin(cmd, intermediate.image().view(), extent, clear);
                    self.slices.bind(cmd, &sets);
                    device.cmd_draw(cmd, 6, plan.count, 0, 0);
                    device.cmd_end_rendering(cmd);
                    cmd_image_barriers(
                        device,
                        cmd,
                        &[image_barrier(
                            image,
                            Access::ColorAttachment,
                            Access::FragmentSampled,
                        )],
                    );
                    self.begin(cmd, target, extent, [0.0; 4]);
                    resolve.bind(cmd, &sets);
                    device.cmd_draw(cmd, 3, 1, 0, 0);
                    device.cmd_end_rendering(cmd);
                }
            }
            _ => {
                let clear = match self.compositing {
                    Compositing::Under => [0.0; 4],
                    _ => [bg[0], bg[1], bg[2], 0.0],
                };
                // SAFETY: upheld by the caller.
                unsafe {
                    self.begin(cmd, target, extent, clear);
                    self.slices.bind(cmd, &sets);
                    device.cmd_draw(cmd, 6, plan.count, 0, 0);
                    if let Some(background) = &self.background {
                        background.bind(cmd, &sets);
                        device.cmd_draw(cmd, 3, 1, 0, 0);
                    }
                    device.cmd_end_rendering(cmd);
                }
            }
        }
        Ok(())
    }

    /// # Safety
    /// `cmd` must be recording outside a rendering scope; `view` in `COLOR_ATTACHMENT_OPTIMAL`.
    unsafe fn begin(
        &self,
        cmd: vk::CommandBuffer,
        view: vk::ImageView,
        extent: vk::Extent2D,
        clear: [f32; 4],
    ) {
        let attachments = [vk::RenderingAttachmentInfo::default()
            .image_view(view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                color: vk::ClearColorValue { float32: clear },
            })];
        let info = vk::RenderingInfo::default()
            .render_area(vk::Rect2D {
                offset: vk::Offset2D::default(),
                extent,
            })
            .layer_count(1)
            .color_attachments(&attachments);
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            device.cmd_begin_rendering(cmd, &info);
            cmd_set_viewport(device, cmd, extent);
        }
    }

    pub fn format(&self) -> TargetFormat {
        self.format
    }

    pub fn compositing(&self) -> Compositing {
        self.compositing
    }
}

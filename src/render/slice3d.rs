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
use super::geometry::RenderGeometry;
use super::offscreen::{end_pass, PassMarks};
use crate::camera::{box_corners, Camera, Projection};
use crate::error::{Error, Result};
use crate::reference::Compositing;
use crate::scene::Gradients;
use crate::shading::ShadingModel;
use crate::target::{RenderTarget, TargetFormat};
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering, Load};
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
    /// Planes perpendicular to the view direction, centred in slabs that tile the box's depth
    /// range in front of the eye.
    pub fn new(camera: &Camera, half: DVec3, spacing: SliceSpacing) -> Result<Self> {
        Self::along(camera.frame().forward, camera.eye, half, spacing, true)
    }

    /// Planes perpendicular to unit `axis`, at depths along it measured from `eye`, tiling the
    /// box's range (only the part in front of the eye when `in_front_only`).
    pub fn along(
        axis: DVec3,
        eye: DVec3,
        half: DVec3,
        spacing: SliceSpacing,
        in_front_only: bool,
    ) -> Result<Self> {
        let depths = box_corners(half).map(|c| (c - eye).dot(axis));
        let nearest = depths.iter().copied().fold(f64::INFINITY, f64::min);
        let nearest = if in_front_only {
            nearest.max(0.0)
        } else {
            nearest
        };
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

/// The uniform block of `shaders/common/frame.glsl` (std140, 336 bytes).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct FrameUniforms {
    pub(crate) clip_from_world: [f32; 16],
    pub(crate) eye: [f32; 4],
    pub(crate) forward: [f32; 4],
    pub(crate) half_extent: [f32; 4],
    pub(crate) background: [f32; 4],
    pub(crate) params: [f32; 4],
    pub(crate) counts: [u32; 4],
    pub(crate) shading: [f32; 4],
    pub(crate) light: [f32; 4],
    pub(crate) voxel: [f32; 4],
    pub(crate) spacing: [f32; 4],
    pub(crate) light_clip_from_world: [f32; 16],
    pub(crate) light_dir: [f32; 4],
    pub(crate) light_color: [f32; 4],
    pub(crate) view_forward: [f32; 4],
}

impl FrameUniforms {
    pub(crate) const BYTES: u64 = 336;

    /// Everything but the counts and the light of shadows: slices along `axis` as `plan`
    /// says, seen by `camera`.
    pub(crate) fn new(
        geometry: &RenderGeometry,
        camera: &Camera,
        (axis, plan): (DVec3, SlicePlan),
        background: [f64; 3],
        shading: Option<&ShadingModel>,
    ) -> Self {
        let v4 = |v: DVec3, w: f64| [v.x as f32, v.y as f32, v.z as f32, w as f32];
        let perspective = if camera.is_orthographic() { 0.0 } else { 1.0 };
        let [bg_r, bg_g, bg_b] = background;
        let twice = geometry.spacing.map(|s| 2.0 * s);
        Self {
            clip_from_world: camera.clip_from_world(geometry.half_extent).to_cols_array(),
            eye: v4(camera.eye, perspective),
            forward: v4(axis, plan.spacing),
            half_extent: v4(geometry.half_extent, plan.first_depth),
            background: v4(
                DVec3::new(bg_r, bg_g, bg_b),
                proxy_margin(camera, geometry.half_extent),
            ),
            params: [
                geometry.scalar_mapping[0],
                geometry.scalar_mapping[1],
                (1.0 / geometry.opacity_unit()) as f32,
                geometry.table_size as f32,
            ],
            counts: [plan.count, 0, 1, 0],
            shading: shading.map_or([1.0, 0.0, 0.0, 1.0], |m| {
                [m.ambient, m.diffuse, m.specular, m.shininess].map(|v| v as f32)
            }),
            light: shading
                .and_then(|m| m.towards_light)
                .map_or([0.0; 4], |l| v4(l, 1.0)),
            voxel: [
                1.0 / geometry.dims[0] as f32,
                1.0 / geometry.dims[1] as f32,
                1.0 / geometry.dims[2] as f32,
                0.0,
            ],
            spacing: v4(DVec3::from_array(twice), 0.0),
            light_clip_from_world: [0.0; 16],
            light_dir: [0.0; 4],
            light_color: [0.0; 4],
            view_forward: v4(camera.frame().forward, 0.0),
        }
    }

    pub(crate) fn to_bytes(self) -> Vec<u8> {
        let floats = |values: &[[f32; 4]]| -> Vec<u8> {
            values
                .iter()
                .flatten()
                .flat_map(|v| v.to_le_bytes())
                .collect()
        };
        let mut bytes: Vec<u8> = self
            .clip_from_world
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        bytes.extend(floats(&[
            self.eye,
            self.forward,
            self.half_extent,
            self.background,
            self.params,
        ]));
        bytes.extend(self.counts.iter().flat_map(|v| v.to_le_bytes()));
        bytes.extend(floats(&[
            self.shading,
            self.light,
            self.voxel,
            self.spacing,
        ]));
        bytes.extend(
            self.light_clip_from_world
                .iter()
                .flat_map(|v| v.to_le_bytes()),
        );
        bytes.extend(floats(&[
            self.light_dir,
            self.light_color,
            self.view_forward,
        ]));
        bytes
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
    gradients: Option<GradientVolume>,
    shading: Option<(ShadingModel, Gradients)>,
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
        let is_extremum = matches!(compositing, Compositing::Mip | Compositing::MinIp);
        // Shading applies to emission; MIP/MinIP and x-ray have no colour to shade.
        let shading =
            shading.filter(|_| matches!(compositing, Compositing::Under | Compositing::Over));
        let precomputed = matches!(shading, Some((_, Gradients::Precomputed)));
        let mut bindings = vec![
            (0, BindingKind::Uniform),
            (1, BindingKind::Sampled),
            (2, BindingKind::Sampled),
        ];
        if is_extremum {
            bindings.push((3, BindingKind::Sampled));
        }
        if precomputed {
            bindings.push((4, BindingKind::Sampled));
        }
        let set = DescriptorSet::with_bindings(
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
            let formats = [color_format];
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
        let fragment = match (is_extremum, shading.is_some(), precomputed) {
            (true, _, _) => "slicing/slice.frag#scalar",
            (false, false, _) => "slicing/slice.frag#emission",
            (false, true, false) => "slicing/slice.frag#emission_shaded",
            (false, true, true) => "slicing/slice.frag#emission_shaded_gradients",
        };
        let gradients = precomputed
            .then(|| GradientVolume::compute_bound(ctx, volume, &set, 4))
            .transpose()?;
        let slices = graphics(
            "slicing/slice.vert#view",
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
            gradients,
            shading,
            geometry: RenderGeometry::new(volume, transfer),
            plan: None,
            background_color: [0.0; 3],
        })
    }

    /// Computes the frame's slice plan and writes its uniforms. Call before recording, while
    /// no earlier frame of this slicer is pending on the GPU.
    pub fn prepare(&mut self, settings: &FrameSettings) -> Result<SlicePlan> {
        let camera = &settings.camera;
        camera.validate()?;
        let half = self.geometry.half_extent;
        let forward = camera.frame().forward;
        let plan = SlicePlan::along(forward, camera.eye, half, settings.spacing, true)?;
        let coverage = match self.compositing {
            Compositing::MinIp => 0,
            _ => 1,
        };
        let back_to_front = u32::from(self.compositing == Compositing::Over);
        let mut uniforms = FrameUniforms::new(
            &self.geometry,
            camera,
            (forward, plan),
            settings.background,
            self.shading.as_ref().map(|(m, _)| m),
        );
        uniforms.counts = [plan.count, back_to_front, coverage, 0];
        let [bg_r, bg_g, bg_b] = settings.background.map(|c| c as f32);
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
        marks: Option<&PassMarks>,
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
                    cmd_begin_rendering(device, cmd, extent, &[(target, Load::DontCare)], None);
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
                    cmd_begin_rendering(device, cmd, extent, &[(target, Load::Clear(clear))], None);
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

    pub fn format(&self) -> TargetFormat {
        self.format
    }

    /// The gradient volume, when shading uses precomputed gradients.
    pub fn gradients(&self) -> Option<&GradientVolume> {
        self.gradients.as_ref()
    }

    pub fn compositing(&self) -> Compositing {
        self.compositing
    }
}

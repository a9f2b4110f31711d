//! Single-pass GPU ray casting (`method = "raycast"`).
//!
//! One full-screen triangle; each fragment builds its pixel's ray exactly as SPEC §4 does,
//! intersects it with the box (the eye is the start for a camera inside), and marches front to
//! back in registers with segments that tile the span exactly, each sampled at its midpoint with
//! the opacity of its own length (SPEC §2). Options, each built only when asked for:
//! - early ray termination at an opacity threshold (1 turns it off);
//! - empty-space skipping over a brick grid ([`super::skipping`]);
//! - jittered ray starts, seeded so images are reproducible;
//! - Blinn-Phong shading with gradients on the fly or from a precomputed gradient volume.

use ash::vk;

use super::blend;
use super::geometry::RenderGeometry;
use super::offscreen::{end_pass, PassMarks};
use super::skipping::{BrickGrid, DEFAULT_BRICK_SIZE};
use crate::camera::{Camera, Projection};
use crate::error::{Error, Result};
use crate::reference::Compositing;
use crate::scene::Gradients;
use crate::shading::ShadingModel;
use crate::target::TargetFormat;
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering, Load};
use crate::vulkan::{Buffer, BufferDesc, Context};

/// What a ray caster is built for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CastOptions {
    pub compositing: Compositing,
    pub format: TargetFormat,
    /// Shading and where its gradients come from; `None`: unshaded.
    pub shading: Option<(ShadingModel, Gradients)>,
    /// Skip empty bricks (emission-absorption and x-ray only: an extremum can lie in a
    /// transparent brick, so MIP/MinIP never skip).
    pub empty_space_skipping: bool,
}

/// What one frame looks like.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CastSettings {
    pub camera: Camera,
    /// Segment length in box units.
    pub step: f64,
    pub background: [f64; 3],
    /// Opacity at which a ray stops; 1 turns termination off.
    pub early_termination: f64,
    /// Seed of jittered ray starts; `None`: no jitter.
    pub jitter_seed: Option<u32>,
}

pub(crate) const UNIFORM_BYTES: u64 = 13 * 16 + 64;

/// A single-pass ray caster for one volume, transfer table and set of options.
pub struct Raycaster {
    ctx: Context,
    options: CastOptions,
    set: DescriptorSet,
    uniforms: Buffer,
    pipeline: Pipeline,
    bricks: Option<BrickGrid>,
    gradients: Option<GradientVolume>,
    geometry: RenderGeometry,
    prepared: bool,
}

impl Raycaster {
    pub fn new(
        ctx: &Context,
        volume: &VolumeTexture,
        transfer: &TransferTexture,
        options: CastOptions,
    ) -> Result<Self> {
        let skipping = options.empty_space_skipping
            && matches!(
                options.compositing,
                Compositing::Under | Compositing::Over | Compositing::XRay
            );
        let precomputed = matches!(options.shading, Some((_, Gradients::Precomputed)));
        let mut bindings = vec![
            (0, BindingKind::Uniform),
            (1, BindingKind::Sampled),
            (2, BindingKind::Sampled),
        ];
        if skipping {
            bindings.push((3, BindingKind::StorageBuffer));
        }
        if precomputed {
            bindings.push((4, BindingKind::Sampled));
        }
        let set = DescriptorSet::with_bindings(
            ctx,
            &bindings,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            "raycast",
        )?;
        let uniforms = Buffer::new(
            ctx,
            BufferDesc::upload(UNIFORM_BYTES, vk::BufferUsageFlags::UNIFORM_BUFFER),
            "raycast uniforms",
        )?;
        set.write_buffer(0, &uniforms);
        let sampled = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        set.write_image(1, volume.image().view(), volume.sampler().raw(), sampled);
        set.write_image(
            2,
            transfer.image().view(),
            transfer.sampler().raw(),
            sampled,
        );
        let bricks = if skipping {
            let grid = BrickGrid::new(ctx, volume, transfer, DEFAULT_BRICK_SIZE)?;
            set.write_buffer(3, grid.flags());
            Some(grid)
        } else {
            None
        };
        let gradients = precomputed
            .then(|| GradientVolume::compute_bound(ctx, volume, &set, 4))
            .transpose()?;
        let variant = match (skipping, options.shading.is_some(), precomputed) {
            (false, false, _) => "plain",
            (false, true, false) => "shaded",
            (false, true, true) => "shaded_gradients",
            (true, false, _) => "skip",
            (true, true, false) => "skip_shaded",
            (true, true, true) => "skip_shaded_gradients",
        };
        let fragment = format!("raycast/raycast.frag#{variant}");
        let layouts = [set.layout()];
        let formats = [options.format.vk()];
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsDesc::new(
                "common/fullscreen.vert",
                &fragment,
                &layouts,
                &formats,
                blend::replace(),
            ),
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            options,
            set,
            uniforms,
            pipeline,
            bricks,
            gradients,
            geometry: RenderGeometry::new(volume, transfer),
            prepared: false,
        })
    }

    /// Writes the frame's uniforms. Call before recording, while no earlier frame of this ray
    /// caster is pending on the GPU.
    pub fn prepare(&mut self, settings: &CastSettings) -> Result<()> {
        let bricks = self.bricks.as_ref().map(|b| (b.grid(), b.brick_size()));
        let bytes = self
            .geometry
            .uniform_bytes(&self.options, settings, bricks)?;
        self.uniforms.write(&bytes)?;
        self.prepared = true;
        Ok(())
    }

    /// Recomputes what depends on the transfer function (the brick flags) after the table this
    /// ray caster was made with was updated.
    pub fn transfer_changed(&mut self) -> Result<()> {
        match &self.bricks {
            Some(grid) => grid.update_visibility(),
            None => Ok(()),
        }
    }

    /// Records the frame into `cmd`, rendering into `target` (an image of this ray caster's
    /// format and `extent`, in `COLOR_ATTACHMENT_OPTIMAL`; every pixel is written).
    ///
    /// # Safety
    /// `cmd` must be recording on this ray caster's device, outside a rendering scope; the
    /// volume and transfer table it was made with must still be alive and in `ShaderSampled`.
    pub unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        target: vk::ImageView,
        extent: vk::Extent2D,
        marks: Option<&PassMarks>,
    ) -> Result<()> {
        if !self.prepared {
            return Err(Error::invalid("Raycaster::prepare was not called"));
        }
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_begin_rendering(device, cmd, extent, &[(target, Load::DontCare)], None);
            self.pipeline.bind(cmd, &[self.set.raw()]);
            device.cmd_draw(cmd, 3, 1, 0, 0);
            device.cmd_end_rendering(cmd);
            end_pass(marks, cmd, "raycast");
        }
        Ok(())
    }

    /// The brick grid, when skipping is on.
    pub fn bricks(&self) -> Option<&BrickGrid> {
        self.bricks.as_ref()
    }

    /// The gradient volume, when shading uses precomputed gradients.
    pub fn gradients(&self) -> Option<&GradientVolume> {
        self.gradients.as_ref()
    }

    pub fn options(&self) -> &CastOptions {
        &self.options
    }
}

/// The ray casters' uniforms.
pub(crate) trait CastUniforms {
    fn uniform_bytes(
        &self,
        options: &CastOptions,
        settings: &CastSettings,
        bricks: Option<([u32; 3], u32)>,
    ) -> Result<Vec<u8>>;
}

impl CastUniforms for RenderGeometry {
    /// The uniform block of `shaders/raycast/cast.glsl` (std140, 272 bytes) for one frame;
    /// `bricks` is the brick grid and brick size when skipping.
    fn uniform_bytes(
        &self,
        options: &CastOptions,
        settings: &CastSettings,
        bricks: Option<([u32; 3], u32)>,
    ) -> Result<Vec<u8>> {
        let camera = &settings.camera;
        camera.validate()?;
        let step = settings.step;
        if !(step.is_finite() && step > 0.0) {
            return Err(Error::invalid(format!(
                "ray step {step} must be positive and finite"
            )));
        }
        let threshold = settings.early_termination;
        if !(threshold > 0.0 && threshold <= 1.0) {
            return Err(Error::invalid(format!(
                "early termination {threshold} must lie in (0, 1]"
            )));
        }
        let frame = camera.frame();
        let (perspective, half_height) = match camera.projection {
            Projection::Perspective { fov_y } => (1.0, (fov_y.to_radians() * 0.5).tan()),
            Projection::Orthographic { height } => (0.0, height * 0.5),
        };
        let half_width = half_height * camera.aspect();
        let v3 = |v: glam::DVec3, w: f64| [v.x as f32, v.y as f32, v.z as f32, w as f32];
        let (coefficients, light) = match &options.shading {
            Some((m, _)) => (
                [m.ambient, m.diffuse, m.specular, m.shininess].map(|v| v as f32),
                m.towards_light.map_or([0.0; 4], |l| v3(l, 1.0)),
            ),
            None => ([1.0, 0.0, 0.0, 1.0], [0.0; 4]),
        };
        let [bg_r, bg_g, bg_b] = settings.background;
        let mode = match options.compositing {
            Compositing::Under | Compositing::Over => 0u32,
            Compositing::XRay => 1,
            Compositing::Mip => 2,
            Compositing::MinIp => 3,
        };
        let (grid, brick_size) = bricks.unwrap_or(([1; 3], DEFAULT_BRICK_SIZE));
        let twice_spacing = self.spacing.map(|s| (2.0 * s) as f32);
        let jitter = if settings.jitter_seed.is_some() {
            1.0
        } else {
            0.0
        };
        let floats: [[f32; 4]; 11] = [
            v3(camera.eye, perspective),
            v3(frame.right, half_width),
            v3(frame.up, half_height),
            v3(frame.forward, step),
            v3(self.half_extent, threshold),
            v3(glam::DVec3::new(bg_r, bg_g, bg_b), jitter),
            [
                self.scalar_mapping[0],
                self.scalar_mapping[1],
                (1.0 / self.opacity_unit()) as f32,
                self.table_size as f32,
            ],
            coefficients,
            light,
            [
                1.0 / self.dims[0] as f32,
                1.0 / self.dims[1] as f32,
                1.0 / self.dims[2] as f32,
                brick_size as f32,
            ],
            [twice_spacing[0], twice_spacing[1], twice_spacing[2], 0.0],
        ];
        let counts = [
            mode,
            settings.jitter_seed.unwrap_or(0),
            camera.width,
            camera.height,
        ];
        let bricks = [grid[0], grid[1], grid[2], 0];
        let clip = camera.clip_from_world(self.half_extent).to_cols_array();
        Ok(floats
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .chain(counts.iter().chain(&bricks).flat_map(|v| v.to_le_bytes()))
            .chain(clip.iter().flat_map(|v| v.to_le_bytes()))
            .collect())
    }
}

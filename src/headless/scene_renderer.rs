//! A scene made ready to render repeatedly: the volume and transfer table uploaded, the target
//! and the method's renderer built once, then any number of frames with any camera of the same
//! size. This is what `dvr render` and the benchmark harness drive.

use ash::vk;

use super::offscreen::{cmd_clear_target, time_frame, FrameTiming};
use super::opaque_scene::{OpaqueScene, DEPTH_FORMAT as OPAQUE_DEPTH_FORMAT};
use crate::camera::{intersect_box, Camera};
use crate::error::{Error, Result};
use crate::model::{Classification, Compositing, Method};
use crate::output::FloatImage;
use crate::render::methods::{self, MethodInputs, MethodRow, Shadows};
use crate::render::renderer::{camera_reach, FrameSettings, Renderer};
use crate::render::shading_of;
use crate::render::Classify;
use crate::scene::Scene;
use crate::target::RenderTarget;
use crate::target::TargetDesc;
use crate::transfer::texture::{table_size_for, TransferTexture};
use crate::view::{DepthDirection, View};
use crate::volume::texture::VolumeTexture;
use crate::volume::Volume;
use crate::vulkan::{Access, Context};

/// What one frame of a [`SceneRenderer`] cost and did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameReport {
    pub timing: FrameTiming,
    /// Slices drawn (slicing methods).
    pub slices: Option<u32>,
    /// Volume samples taken: slice fragments for slicing (the fragment count), or the sum over
    /// pixels of the segments along each ray for ray casting (before termination or skipping).
    pub samples: Option<u64>,
}

/// A GPU method ready to render frames of one scene.
pub struct SceneRenderer {
    ctx: Context,
    scene: Scene,
    half_extent: glam::DVec3,
    // Declared before the textures it samples, so it is dropped first.
    renderer: Box<dyn Renderer>,
    /// The scene's `[[opaque]]` quads, drawn as a host would before the volume.
    opaque: Option<OpaqueScene>,
    warnings: Vec<String>,
    target: RenderTarget,
    _table: TransferTexture,
    _texture: VolumeTexture,
}

impl SceneRenderer {
    /// Uploads `volume` (the scene's volume) and builds the scene's method.
    pub fn new(ctx: &Context, scene: &Scene, volume: &Volume) -> Result<Self> {
        if !methods::row(scene.render.method).runs_on_gpu() {
            return Err(Error::invalid(
                "the reference renders on the CPU (headless::render_scene)",
            ));
        }
        let options = super::upload_options(scene, ctx, volume);
        let texture = VolumeTexture::upload(ctx, volume, options)?;
        let table = TransferTexture::new(ctx, &scene.transfer, table_size_for(ctx))?;
        let camera = scene.camera;
        let format = scene.render.framebuffer;
        let target = RenderTarget::new(ctx, camera.width, camera.height, format)?;
        let opaque = (!scene.opaque.is_empty())
            .then(|| {
                OpaqueScene::new(
                    ctx,
                    &scene.opaque,
                    format.vk(),
                    target.extent(),
                    DepthDirection::Reversed,
                )
            })
            .transpose()?;
        let desc = TargetDesc {
            depth_format: opaque.as_ref().map(|_| OPAQUE_DEPTH_FORMAT),
            ..target.desc()
        };
        let (renderer, warning) = build_renderer(ctx, scene, (&texture, &table), &desc)?;
        Ok(Self {
            ctx: ctx.clone(),
            scene: scene.clone(),
            half_extent: volume.half_extent(),
            renderer,
            opaque,
            warnings: warning.into_iter().collect(),
            target,
            _table: table,
            _texture: texture,
        })
    }

    /// Renders one frame with `camera` (of the scene's image size) and measures it; the image
    /// stays on the GPU until [`Self::read_image`].
    pub fn render(&mut self, camera: &Camera) -> Result<FrameReport> {
        if (camera.width, camera.height) != (self.scene.camera.width, self.scene.camera.height) {
            return Err(Error::invalid(
                "a SceneRenderer renders at the scene's image size",
            ));
        }
        let render = &self.scene.render;
        let settings = frame_settings(&self.scene, camera);
        let view = settings.view;
        // SAFETY: every earlier frame of this renderer was submitted and waited for
        // (`time_frame`).
        let plan = unsafe { self.renderer.prepare(0, &settings)? };
        let renderer = &*self.renderer;
        let opaque = self.opaque.as_ref();
        let background = render.background;
        let device = self.ctx.device();
        // SAFETY: this renderer owns the textures its method samples, the opaque scene and
        // the target it was made for.
        let timing = unsafe {
            time_frame(&self.ctx, &self.target, |cmd, target, marks| {
                let target = match opaque {
                    Some(scene) => scene.cmd_draw(cmd, target, background, view.clip_from_box()),
                    None => {
                        cmd_clear_target(device, cmd, target, background);
                        *target
                    }
                };
                renderer.cmd_draw(cmd, 0, &target, marks)
            })?
        };
        let samples = match plan.slices {
            Some(_) => timing.fragments,
            None => {
                let step = render.sampling.step(self.half_extent);
                Some(ray_samples(camera, self.half_extent, step))
            }
        };
        Ok(FrameReport {
            timing,
            slices: plan.slices,
            samples,
        })
    }

    /// The context it renders with.
    pub fn context(&self) -> &Context {
        &self.ctx
    }

    /// The last frame's image.
    pub fn read_image(&self) -> Result<FloatImage> {
        self.target.read_back(&self.ctx, Access::ColorAttachment)
    }

    /// What differs from what the scene asked for (see [`resolve_method`]).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The method that renders (see [`resolve_method`]).
    pub fn method(&self) -> Method {
        self.renderer.method()
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The target's extent.
    pub fn extent(&self) -> vk::Extent2D {
        self.target.extent()
    }
}

/// The renderer of `scene`'s method (see [`resolve_method`]) for `textures` (its volume and
/// transfer table) and `target`, the scene's settings applied: what a host embedding a scene
/// file builds. Returns it with a warning when the method that renders is not the one the
/// scene names.
pub fn build_renderer(
    ctx: &Context,
    scene: &Scene,
    textures: (&VolumeTexture, &TransferTexture),
    target: &TargetDesc,
) -> Result<(Box<dyn Renderer>, Option<String>)> {
    let shadow = scene.shadow.as_ref().and_then(|s| s.light());
    let (method, warning) = resolve_method(
        scene.render.method,
        shadow.is_some(),
        scene.render.compositing,
    )?;
    let row = methods::row(method);
    let light_extent = |light| {
        let extent = scene
            .shadow
            .as_ref()
            .and_then(|s| s.light_resolution)
            .map_or(target.extent, |[width, height]| vk::Extent2D {
                width,
                height,
            });
        (light, extent)
    };
    let inputs = MethodInputs {
        textures,
        target,
        compositing: scene.render.compositing,
        framebuffer: scene.render.framebuffer,
        shading: shading_of(scene),
        classify: scene_classify(scene, textures.0, row)?,
        empty_space_skipping: scene.render.empty_space_skipping,
        stack_correction: scene.render.slice2d_correction,
        light: shadow.map(light_extent),
    };
    Ok((row.build(ctx, &inputs)?, warning))
}

/// How `scene` classifies on `row`'s method: pre with its classified format (checked),
/// pre-integration with a table for its step where the integral has segments (an extremum
/// classifies post) and the method pre-integrates, else post.
fn scene_classify(scene: &Scene, volume: &VolumeTexture, row: &MethodRow) -> Result<Classify> {
    if let Some(format) = scene.pre_classification()? {
        return Ok(Classify::Pre(format));
    }
    let segments = !scene.render.compositing.is_extremum();
    let integrates = row.classifies(Classification::PreIntegrated);
    Ok(
        if scene.classification == Classification::PreIntegrated && segments && integrates {
            Classify::PreIntegrated {
                segment: scene.render.sampling.step(volume.half_extent()),
            }
        } else {
            Classify::Post
        },
    )
}

/// The method that renders a scene, and a warning when it is not the one the scene names
/// (each method's [`Shadows`] in the method table).
///
/// - `slice3d` with a `[shadow]` table is half-angle slicing; `halfangle` without one is an
///   error.
/// - Shadows light emission-absorption only: with `mip`, `minip` or `xray` the light is left
///   out (as the reference does), with a warning.
/// - Ray casters and object-aligned slicing cast no shadows: a `[shadow]` scene renders with
///   `halfangle`, with a warning, rather than not at all.
pub fn resolve_method(
    method: Method,
    shadows: bool,
    compositing: Compositing,
) -> Result<(Method, Option<String>)> {
    let mut warning = None;
    let lit = shadows && compositing.is_emission_absorption();
    if shadows && !lit {
        warning = Some(format!(
            "shadows (docs/MODEL.md §6) light emission-absorption only; rendering {compositing} without the [shadow] light"
        ));
    }
    let resolved = match methods::row(method).shadows {
        Shadows::Casts { .. } if lit => method,
        Shadows::Casts { .. } if !shadows => {
            return Err(Error::invalid(format!(
                "method {method} needs a [shadow] table (docs/MODEL.md §6)"
            )))
        }
        Shadows::Casts { unlit } => unlit,
        Shadows::RendersWith {
            method: lit_by,
            warns,
        } if lit => {
            if warns {
                warning = Some(format!(
                    "method {method} casts no shadows; rendering the [shadow] scene with {lit_by}"
                ));
            }
            lit_by
        }
        Shadows::RendersWith { .. } => method,
        Shadows::Evaluates => {
            return Err(Error::invalid(format!(
                "method {method} has no GPU renderer"
            )))
        }
    };
    Ok((resolved, warning))
}

/// The method that renders `scene` ([`resolve_method`] with its `[shadow]` light), or the one
/// it names where that cannot render it (estimates then describe the nearest method).
pub fn rendering_method(scene: &Scene) -> Method {
    let render = &scene.render;
    let lit = scene.shadow.as_ref().and_then(|s| s.light()).is_some();
    resolve_method(render.method, lit, render.compositing).map_or(render.method, |(m, _)| m)
}

/// The frame `scene`'s settings ask for, seen through `camera` (the scene's or a host's, such
/// as the viewer's orbiting one): its view reaching the box and the opaque quads, its
/// sampling, early termination and jitter.
pub fn frame_settings(scene: &Scene, camera: &Camera) -> FrameSettings {
    let render = &scene.render;
    FrameSettings {
        view: View::of_camera(camera, scene_reach(camera, scene)),
        sampling: render.sampling,
        early_termination: render.early_termination,
        jitter_seed: render.jitter.then_some(render.jitter_seed),
    }
}

/// How far an orthographic camera's depth range must reach for `scene`: its box and its
/// opaque quads, with room to spare.
fn scene_reach(camera: &Camera, scene: &Scene) -> f64 {
    let forward = camera.frame().forward;
    scene
        .opaque
        .iter()
        .flat_map(|q| q.corners)
        .map(|c| 2.0 * (c - camera.eye).dot(forward) + 1.0)
        .fold(camera_reach(camera), f64::max)
}

/// Segments a ray caster marches for `camera`: per pixel, its path through the box over `step`.
pub fn ray_samples(camera: &Camera, half: glam::DVec3, step: f64) -> u64 {
    (0..camera.height)
        .flat_map(|py| (0..camera.width).map(move |px| (px, py)))
        .map(|(px, py)| {
            intersect_box(&camera.ray(px, py), half)
                .map_or(0, |(t0, t1)| ((t1 - t0) / step).ceil() as u64)
        })
        .sum()
}

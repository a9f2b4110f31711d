//! A scene made ready to render repeatedly: the volume and transfer table uploaded, the target
//! and the method's renderer built once, then any number of frames with any camera of the same
//! size. This is what `dvr render` and the benchmark harness drive.

use ash::vk;

use super::halfangle::HalfAngle;
use super::offscreen::{time_frame, FrameTiming, RecordFrame};
use super::raycast::{CastOptions, CastSettings, Raycaster};
use super::raycast_multipass::{MultipassRaycaster, DEFAULT_STEPS_PER_PASS};
use super::slice3d::{FrameSettings, Slice3d, SliceSpacing};
use super::{check_method, shading_of, step_of};
use crate::camera::{intersect_box, Camera};
use crate::error::{Error, Result};
use crate::output::FloatImage;
use crate::reference::Compositing;
use crate::scene::{Sampling, Scene};
use crate::shading::ShadowLight;
use crate::target::RenderTarget;
use crate::transfer::texture::{TransferTexture, DEFAULT_TABLE_SIZE};
use crate::volume::texture::{UploadOptions, VolumeTexture};
use crate::volume::Volume;
use crate::vulkan::{Access, Context};

enum Method {
    Slice3d(Box<Slice3d>),
    HalfAngle(Box<HalfAngle>),
    Raycast(Box<Raycaster>),
    Multipass(Box<MultipassRaycaster>),
}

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
    step: f64,
    // Declared before the textures it samples, so it is dropped first.
    method: Method,
    warnings: Vec<String>,
    target: RenderTarget,
    _table: TransferTexture,
    _texture: VolumeTexture,
}

impl SceneRenderer {
    /// Uploads `volume` (the scene's volume) and builds the scene's method.
    pub fn new(ctx: &Context, scene: &Scene, volume: &Volume) -> Result<Self> {
        let method_name = scene.render.method.as_str();
        check_method(method_name)?;
        if method_name == "reference" {
            return Err(Error::invalid(
                "the reference renders on the CPU (render::render_scene)",
            ));
        }
        let texture = VolumeTexture::upload(ctx, volume, UploadOptions::default())?;
        let table = TransferTexture::new(ctx, &scene.transfer, DEFAULT_TABLE_SIZE)?;
        let camera = scene.camera;
        let format = scene.render.framebuffer;
        let target = RenderTarget::new(ctx, camera.width, camera.height, format)?;
        let cast_options = CastOptions {
            compositing: scene.render.compositing,
            format,
            shading: shading_of(scene),
            empty_space_skipping: scene.render.empty_space_skipping,
        };
        let shadow = scene.shadow.as_ref().and_then(ShadowLight::from_scene);
        let (method_name, warning) =
            resolve_method(method_name, shadow.is_some(), scene.render.compositing)?;
        let method = match method_name {
            "halfangle" => {
                let light = shadow.ok_or_else(|| {
                    Error::invalid("method halfangle needs a [shadow] table (SPEC §6)")
                })?;
                let light_extent = scene
                    .shadow
                    .as_ref()
                    .and_then(|s| s.light_resolution)
                    .map_or(target.extent(), |[width, height]| vk::Extent2D {
                        width,
                        height,
                    });
                Method::HalfAngle(Box::new(HalfAngle::new(
                    ctx,
                    &texture,
                    &table,
                    format,
                    shading_of(scene),
                    light,
                    light_extent,
                )?))
            }
            "raycast" => Method::Raycast(Box::new(Raycaster::new(
                ctx,
                &texture,
                &table,
                cast_options,
            )?)),
            "raycast-multipass" => Method::Multipass(Box::new(MultipassRaycaster::new(
                ctx,
                &texture,
                &table,
                cast_options,
                target.extent(),
                DEFAULT_STEPS_PER_PASS,
            )?)),
            _ => Method::Slice3d(Box::new(Slice3d::new(
                ctx,
                &texture,
                &table,
                scene.render.compositing,
                format,
                target.extent(),
                shading_of(scene),
            )?)),
        };
        Ok(Self {
            ctx: ctx.clone(),
            scene: scene.clone(),
            half_extent: volume.half_extent(),
            step: step_of(scene.render.sampling, volume),
            method,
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
        let cast_settings = CastSettings {
            camera: *camera,
            step: self.step,
            background: render.background,
            early_termination: render.early_termination,
            jitter_seed: render.jitter.then_some(render.jitter_seed),
        };
        let (recorder, slices): (&dyn RecordFrame, Option<u32>) = match &mut self.method {
            Method::Slice3d(slicer) => {
                let plan = slicer.prepare(&FrameSettings {
                    camera: *camera,
                    spacing: slice_spacing(render.sampling),
                    background: render.background,
                })?;
                (&**slicer, Some(plan.count))
            }
            Method::HalfAngle(slicer) => {
                let plan = slicer.prepare(&FrameSettings {
                    camera: *camera,
                    spacing: slice_spacing(render.sampling),
                    background: render.background,
                })?;
                (&**slicer, Some(plan.slices.count))
            }
            Method::Raycast(caster) => {
                caster.prepare(&cast_settings)?;
                (&**caster, None)
            }
            Method::Multipass(caster) => {
                caster.prepare(&cast_settings)?;
                (&**caster, None)
            }
        };
        // SAFETY: this renderer owns the textures its method samples and the target it was
        // made for.
        let timing = unsafe { time_frame(&self.ctx, recorder, &self.target)? };
        let samples = match slices {
            Some(_) => timing.fragments,
            None => Some(ray_samples(camera, self.half_extent, self.step)),
        };
        Ok(FrameReport {
            timing,
            slices,
            samples,
        })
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
    pub fn method(&self) -> &'static str {
        match self.method {
            Method::Slice3d(_) => "slice3d",
            Method::HalfAngle(_) => "halfangle",
            Method::Raycast(_) => "raycast",
            Method::Multipass(_) => "raycast-multipass",
        }
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The target's extent.
    pub fn extent(&self) -> vk::Extent2D {
        self.target.extent()
    }
}

/// A scene's sampling as slice spacing.
fn slice_spacing(sampling: Sampling) -> SliceSpacing {
    match sampling {
        Sampling::Step(step) => SliceSpacing::Step(step),
        Sampling::Slices(count) => SliceSpacing::Count(count),
    }
}

/// The method that renders a scene, and a warning when it is not the one the scene names.
///
/// - `slice3d` with a `[shadow]` table is half-angle slicing; `halfangle` without one is an
///   error.
/// - Shadows light emission-absorption only: with `mip`, `minip` or `xray` the light is left
///   out (as the reference does), with a warning.
/// - Ray casters cast no shadows yet: a `[shadow]` scene renders with `halfangle`, with a
///   warning, rather than not at all.
/// - `slice2d` (object-aligned stacks) is not implemented yet: it renders with `slice3d`.
pub fn resolve_method(
    method: &str,
    shadows: bool,
    compositing: Compositing,
) -> Result<(&'static str, Option<String>)> {
    let (method, mut warning): (&str, Option<String>) = match method {
        "slice2d" => (
            "slice3d",
            Some("method slice2d (object-aligned stacks) is not implemented yet; rendering with slice3d".into()),
        ),
        other => (other, None),
    };
    let lit = shadows && compositing.is_emission_absorption();
    if shadows && !lit {
        warning = Some(format!(
            "shadows (SPEC §6) light emission-absorption only; rendering {} without the [shadow] light",
            compositing.name()
        ));
    }
    let resolved = match (method, lit) {
        ("slice3d" | "halfangle", true) => "halfangle",
        ("halfangle", false) if !shadows => {
            return Err(Error::invalid(
                "method halfangle needs a [shadow] table (SPEC §6)",
            ))
        }
        ("slice3d" | "halfangle", false) => "slice3d",
        ("raycast" | "raycast-multipass", true) => {
            warning = Some(format!(
                "method {method} casts no shadows yet; rendering the [shadow] scene with halfangle"
            ));
            "halfangle"
        }
        ("raycast", false) => "raycast",
        ("raycast-multipass", false) => "raycast-multipass",
        _ => {
            return Err(Error::invalid(format!(
                "method {method:?} has no GPU renderer"
            )))
        }
    };
    Ok((resolved, warning))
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

//! The renderers, one method per module, and the headless driver that renders a scene.
//!
//! Methods (the scene's `render.method`):
//! - `slice3d`: view-aligned 3D-texture slicing ([`slice3d`]);
//! - `reference`: the CPU reference ([`crate::reference`]), the oracle the others are
//!   measured against.

pub mod blend;
pub mod offscreen;
pub mod slice3d;

use crate::error::{Error, Result};
use crate::output::FloatImage;
use crate::reference::{render_reference, ReferenceOptions};
use crate::scene::{Sampling, Scene};
use crate::target::RenderTarget;
use crate::transfer::texture::{TransferTexture, DEFAULT_TABLE_SIZE};
use crate::volume::texture::{UploadOptions, VolumeTexture};
use crate::volume::Volume;
use crate::vulkan::Context;
use slice3d::{FrameSettings, Slice3d, SliceSpacing};

/// The methods `render.method` accepts.
pub const METHODS: [&str; 2] = ["slice3d", "reference"];

/// Refuses a method that is not implemented, listing those that are.
pub fn check_method(method: &str) -> Result<()> {
    if METHODS.contains(&method) {
        Ok(())
    } else {
        Err(Error::invalid(format!(
            "render.method {method:?} is not implemented; available: {}",
            METHODS.join(", ")
        )))
    }
}

/// Whether `method` runs on the GPU (and so needs a Vulkan context).
pub fn needs_gpu(method: &str) -> bool {
    method != "reference"
}

/// An image rendered headless, with what it cost.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: FloatImage,
    /// GPU time of the frame (timestamp queries), in milliseconds; `None` on the CPU.
    pub gpu_ms: Option<f64>,
    /// Slices drawn, for slicing methods.
    pub slices: Option<u32>,
}

/// The reference's segment length for a scene: its step, but no longer than a quarter voxel of
/// the longest axis, so the reference stays close to the integral it stands for.
pub fn reference_step(scene: &Scene, volume: &Volume) -> f64 {
    let quarter_voxel = 0.25 / f64::from(volume.dims().into_iter().max().unwrap_or(1));
    let step = match scene.render.sampling {
        Sampling::Step(step) => step,
        Sampling::Slices(count) => 1.0 / f64::from(count.max(1)),
    };
    step.min(quarter_voxel)
}

/// Renders `scene` (whose volume is `volume`) with its method. `ctx` is needed for GPU methods.
pub fn render_scene(ctx: Option<&Context>, scene: &Scene, volume: &Volume) -> Result<Rendered> {
    let method = scene.render.method.as_str();
    if method == "reference" {
        let options = ReferenceOptions {
            step: reference_step(scene, volume),
            background: scene.render.background,
        };
        let image = render_reference(
            volume,
            &scene.transfer,
            &scene.camera,
            scene.render.compositing,
            &options,
        )?;
        return Ok(Rendered {
            image,
            gpu_ms: None,
            slices: None,
        });
    }
    check_method(method)?;
    let ctx = ctx.ok_or_else(|| Error::invalid(format!("method {method} needs a GPU context")))?;
    let texture = VolumeTexture::upload(ctx, volume, UploadOptions::default())?;
    let table = TransferTexture::new(ctx, &scene.transfer, DEFAULT_TABLE_SIZE)?;
    let camera = scene.camera;
    let format = scene.render.framebuffer;
    let target = RenderTarget::new(ctx, camera.width, camera.height, format)?;
    let mut slicer = Slice3d::new(
        ctx,
        &texture,
        &table,
        volume.half_extent(),
        scene.render.compositing,
        format,
        target.extent(),
    )?;
    let spacing = match scene.render.sampling {
        Sampling::Step(step) => SliceSpacing::Step(step),
        Sampling::Slices(count) => SliceSpacing::Count(count),
    };
    let settings = FrameSettings {
        camera,
        spacing,
        background: scene.render.background,
    };
    let rendered = offscreen::render_slices(ctx, &mut slicer, &target, &settings)?;
    Ok(Rendered {
        image: rendered.image,
        gpu_ms: Some(rendered.gpu_ms),
        slices: Some(rendered.plan.count),
    })
}

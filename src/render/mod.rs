//! The renderers, one method per module (mirroring `shaders/`), the contract they share
//! ([`Renderer`]), and the headless driver that renders a scene.
//!
//! Methods (the scene's `render.method`, [`Method`]):
//! - `slice3d`: view-aligned 3D-texture slicing ([`slicing::Slice3d`]);
//! - `halfangle`: half-angle slicing with volumetric shadows ([`slicing::HalfAngle`]);
//!   `slice3d` with a `[shadow]` table renders this way;
//! - `raycast`: single-pass ray casting ([`raycast::Raycaster`]);
//! - `raycast-multipass`: the course's multi-pass ray casting
//!   ([`raycast::MultipassRaycaster`]);
//! - `reference`: the CPU reference ([`crate::reference`]), the oracle the others are
//!   measured against.

pub(crate) mod bindings;
pub mod blend;
pub(crate) mod composite;
pub mod footprint;
pub(crate) mod geometry;
pub mod offscreen;
pub mod opaque_scene;
pub mod raycast;
pub mod renderer;
pub mod scene_renderer;
pub mod skipping;
pub mod slicing;
pub mod tolerance;

pub use renderer::{
    camera_reach, DepthView, FramePlan, FrameSettings, Renderer, TargetDesc, TargetView,
};

use crate::error::{Error, Result};
use crate::model::{
    Classification, ClassifiedFormat, Compositing, Gradients, Method, ShadingModel,
};
use crate::output::FloatImage;
use crate::reference::{render_reference, ReferenceOptions};
use crate::scene::{Scene, Shadow};
use crate::volume::Volume;
use crate::vulkan::Context;
use scene_renderer::SceneRenderer;

/// An image rendered headless, with what it cost.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: FloatImage,
    /// GPU time of the frame (timestamp queries), in milliseconds; `None` on the CPU.
    pub gpu_ms: Option<f64>,
    /// Slices drawn, for slicing methods.
    pub slices: Option<u32>,
    /// The method that rendered (`slice3d` with a `[shadow]` table renders as `halfangle`).
    pub method: Method,
    /// What differs from what the scene asked for, one line each.
    pub warnings: Vec<String>,
    /// What the GPU method built on the device while it rendered; `None` on the CPU.
    pub resources: Option<crate::vulkan::ResourceReport>,
}

/// The scene's shading model and gradient source, if it asks for shading.
pub(crate) fn shading_of(scene: &Scene) -> Option<(ShadingModel, Gradients)> {
    scene
        .shading
        .as_ref()
        .map(|s| (ShadingModel::from(s), s.gradients))
}

/// How a renderer classifies its samples (docs/MODEL.md §3).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub enum Classify {
    /// The scalar interpolated, then classified through the transfer table.
    #[default]
    Post,
    /// The voxels classified into a classified volume of this format, which is interpolated.
    Pre(ClassifiedFormat),
    /// Segments looked up in a pre-integration table for segments of `segment` box units
    /// (other lengths scale its depth exactly, its colour with the opacity).
    PreIntegrated { segment: f64 },
}

impl Classify {
    /// The classified volume's format, under [`Classify::Pre`].
    pub fn classified(self) -> Option<ClassifiedFormat> {
        match self {
            Self::Pre(format) => Some(format),
            _ => None,
        }
    }

    /// The pre-integration table's segment length, under [`Classify::PreIntegrated`].
    pub fn preintegration(self) -> Option<f64> {
        match self {
            Self::PreIntegrated { segment } => Some(segment),
            _ => None,
        }
    }

    /// Refuses what `compositing` cannot do: an extremum has no segments to pre-integrate and
    /// keeps no scalar once classified before interpolation.
    pub(crate) fn check(self, compositing: Compositing) -> Result<()> {
        match self {
            Self::Post => Ok(()),
            _ if !compositing.is_extremum() => Ok(()),
            Self::Pre(_) => Err(crate::reference::pre_with_extremum(compositing)),
            Self::PreIntegrated { .. } => Err(Error::invalid(format!(
                "pre-integration has no segments to integrate under {}: classify post",
                compositing.name()
            ))),
        }
    }
}

/// The reference's segment length for a scene: its step, but no longer than a quarter voxel of
/// the longest axis, so the reference stays close to the integral it stands for.
pub fn reference_step(scene: &Scene, volume: &Volume) -> f64 {
    let quarter_voxel = 0.25 / f64::from(volume.dims().into_iter().max().unwrap_or(1));
    scene
        .render
        .sampling
        .step(volume.half_extent())
        .min(quarter_voxel)
}

/// The reference's options for `scene`: its background, shading, shadows and opaque quads, at
/// [`reference_step`], exact (no device precision, no table).
pub fn reference_options(scene: &Scene, volume: &Volume) -> ReferenceOptions {
    ReferenceOptions {
        step: reference_step(scene, volume),
        background: scene.render.background,
        shading: scene.shading.as_ref().map(ShadingModel::from),
        shadow: scene.shadow.as_ref().and_then(Shadow::light),
        opaque: scene.opaque.clone(),
        weight_precision: None,
        table_size: None,
        precomputed_gradients: false,
        pre_classified: (scene.classification == Classification::Pre).then_some(None),
        end_shift: 0.0,
        step_axis: None,
        phase: 0.0,
    }
}

/// Renders `scene` (whose volume is `volume`) with its method. `ctx` is needed for GPU methods.
pub fn render_scene(ctx: Option<&Context>, scene: &Scene, volume: &Volume) -> Result<Rendered> {
    let method = scene.render.method;
    if method == Method::Reference {
        let image = render_reference(
            volume,
            &scene.transfer,
            &scene.camera,
            scene.render.compositing,
            &reference_options(scene, volume),
        )?;
        return Ok(Rendered {
            image,
            gpu_ms: None,
            slices: None,
            method: Method::Reference,
            warnings: Vec::new(),
            resources: None,
        });
    }
    let ctx = ctx.ok_or_else(|| Error::invalid(format!("method {method} needs a GPU context")))?;
    let mut renderer = SceneRenderer::new(ctx, scene, volume)?;
    let report = renderer.render(&scene.camera)?;
    Ok(Rendered {
        image: renderer.read_image()?,
        gpu_ms: Some(report.timing.gpu_ms),
        slices: report.slices,
        method: renderer.method(),
        warnings: renderer.warnings().to_vec(),
        resources: Some(ctx.resources()),
    })
}

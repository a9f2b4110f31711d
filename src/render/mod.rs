//! The renderers, one method per module (mirroring `shaders/`), and the contract and
//! vocabulary they share ([`Renderer`], [`Classify`]). The headless driver that renders a
//! scene stands above them, in [`crate::headless`].
//!
//! Methods (the scene's `render.method`, [`Method`](crate::model::Method)), each a row of the
//! method table ([`methods`]: what it is, supports and builds, and its constructor):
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
pub(crate) mod geometry;
pub mod methods;
pub mod raycast;
pub mod renderer;
pub mod skipping;
pub mod slicing;

pub use crate::target::{DepthView, HostScope, TargetDesc, TargetView};
pub use renderer::{camera_reach, FramePlan, FrameSettings, Recording, Renderer};

use crate::error::{Error, Result};
use crate::model::{ClassifiedFormat, Compositing, Gradients, ShadingModel};
use crate::scene::Scene;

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
            Self::Pre(_) => Err(crate::model::pre_with_extremum(compositing)),
            Self::PreIntegrated { .. } => Err(Error::invalid(format!(
                "pre-integration has no segments to integrate under {}: classify post",
                compositing.name()
            ))),
        }
    }
}

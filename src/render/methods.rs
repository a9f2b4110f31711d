//! The method table: for each [`Method`], what it is, what it supports, what it builds on the
//! device beside the volume and the tables, and how its renderer is made. Everything that
//! depends on the method reads its row: the headless driver building a scene's renderer and
//! resolving shadows, the memory footprint, the unused-settings warnings, the tolerance's
//! choice and the testing budget. The one match over `Method` is [`row`], exhaustive, so a
//! new method does not compile until its row is written (docs/ARCHITECTURE.md).

use ash::vk;

use super::raycast::{CastOptions, MultipassRaycaster, Raycaster, DEFAULT_STEPS_PER_PASS};
use super::slicing::{HalfAngle, Slice2d, Slice3d, SliceOptions, SLICE2D_REFUSES_BRICKS};
use super::{Classify, Renderer, TargetDesc};
use crate::error::{Error, Result};
use crate::model::{
    Classification, Compositing, Gradients, Method, ShadingModel, ShadowLight, TargetFormat,
};
use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::Context;

/// What a method is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Composites textured planes through the box with hardware blending, one blend per plane.
    Slicer(Planes),
    /// Marches rays through the box in a fragment shader, one write per pixel.
    Caster,
    /// The CPU reference: the integral, evaluated exactly.
    Reference,
}

/// Which planes a slicer draws: where its samples fall along a ray.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Planes {
    /// Perpendicular to the view direction, `step` apart along it.
    ViewAligned,
    /// The stack of the volume's axis nearest the view, `step` apart along that axis: a ray
    /// at an angle to it samples `step / cos` apart.
    ObjectAligned,
    /// Halfway between the view and the light (half-angle slicing).
    HalfAngle,
}

/// The settings and inputs a method honours.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Supports {
    /// The compositing modes it renders.
    pub compositing: &'static [Compositing],
    /// The classifications it renders; another renders post-interpolative classification.
    pub classifications: &'static [Classification],
    /// Blinn-Phong shading from gradients.
    pub shading: bool,
    /// `render.early_termination`: rays stop where their opacity reaches it.
    pub early_termination: bool,
    /// `render.empty_space_skipping`: empty bricks are skipped.
    pub empty_space_skipping: bool,
    /// `render.jitter`: ray starts offset per pixel.
    pub jitter: bool,
    /// `render.slice2d_correction`: opacity corrected for the ray's spacing between planes.
    pub stack_correction: bool,
    /// A scene's `[[opaque]]` quads, through their depth.
    pub opaque_geometry: bool,
    /// A host's depth buffer bounding the rays ([`crate::target::DepthView`]).
    pub host_depth: bool,
    /// Volumes kept as bricks in a pool, sampled through the page table.
    pub bricked_volumes: BrickedVolumes,
}

/// Whether a method renders a bricked volume ([`crate::volume::texture::VolumeTexture::bricks`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BrickedVolumes {
    /// Its samples go through the page table, equal to the single image's.
    Renders,
    /// It cannot, for the reason given (one line).
    Refuses(&'static str),
}

/// Every compositing mode.
const EVERY_MODE: &[Compositing] = &Compositing::ALL;
/// Every classification.
const EVERY_CLASSIFICATION: &[Classification] = &[
    Classification::Post,
    Classification::Pre,
    Classification::PreIntegrated,
];

/// What a method does with a scene's `[shadow]` light.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Shadows {
    /// It casts them, and needs the light: without one (or where the compositing mode is not
    /// emission-absorption) `unlit` renders instead.
    Casts { unlit: Method },
    /// It casts none: a lit scene renders with `method`, with a warning when `warns`.
    RendersWith { method: Method, warns: bool },
    /// It evaluates the light itself (the reference).
    Evaluates,
}

/// What a method builds on the device beyond the volume, the transfer table and the target,
/// each where the scene's settings ask for it (sized in `headless::footprint`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Derived {
    /// The pre-integration table, under pre-integration of a mode with segments.
    PreintegrationTable,
    /// The opacity per step, for post-classified segments of a mode with segments.
    StepTable,
    /// The empty-space skipping grid, where skipping is on.
    BrickGrid,
    /// The three axis-aligned stacks of 2D slices.
    SliceStacks,
    /// The light buffer of half-angle slicing.
    LightBuffer,
    /// An intermediate of the target's size, under every compositing mode.
    EyeBuffer,
    /// An intermediate of the target's size, under every compositing mode but `over`.
    BlendIntermediate,
    /// The stencil that draws planes' interiors, where no opaque depth is given.
    PlaneStencil,
    /// The multi-pass caster's entry, ray and start images, accumulation and depth.
    MultipassTargets,
}

/// What a method's renderer is made from: the textures it samples, the target it draws into,
/// and the settings (a scene's, or a host's).
#[derive(Clone, Copy)]
pub struct MethodInputs<'a> {
    pub textures: (&'a VolumeTexture, &'a TransferTexture),
    pub target: &'a TargetDesc,
    pub compositing: Compositing,
    /// The target's format.
    pub framebuffer: TargetFormat,
    /// Shading and where its gradients come from; `None`: unshaded.
    pub shading: Option<(ShadingModel, Gradients)>,
    pub classify: Classify,
    pub empty_space_skipping: bool,
    pub stack_correction: bool,
    /// The shadow light and the light buffer's extent, for a method that casts shadows.
    pub light: Option<(ShadowLight, vk::Extent2D)>,
}

/// Builds a method's renderer.
pub type Build = fn(&Context, &MethodInputs<'_>) -> Result<Box<dyn Renderer>>;

/// One row of the method table.
#[derive(Clone, Copy, Debug)]
pub struct MethodRow {
    pub method: Method,
    /// What it is called in prose ("view-aligned slicing").
    pub title: &'static str,
    pub kind: Kind,
    pub supports: Supports,
    pub shadows: Shadows,
    pub builds: &'static [Derived],
    /// `None`: it renders on the CPU.
    pub build: Option<Build>,
}

impl MethodRow {
    /// Whether it renders on the GPU (and so needs a Vulkan context).
    pub fn runs_on_gpu(&self) -> bool {
        self.build.is_some()
    }

    /// Whether it slices (its frames report a slice count, one blend per slice).
    pub fn slices(&self) -> bool {
        matches!(self.kind, Kind::Slicer(_))
    }

    /// Whether it builds `derived` (where the scene asks for it).
    pub fn builds(&self, derived: Derived) -> bool {
        self.builds.contains(&derived)
    }

    /// Whether it renders `classification` as such.
    pub fn classifies(&self, classification: Classification) -> bool {
        self.supports.classifications.contains(&classification)
    }

    /// Whether it stops rays early under `compositing`: the modes whose opacity saturates
    /// (emission-absorption and x-ray), on a method that terminates.
    pub fn terminates(&self, compositing: Compositing) -> bool {
        self.supports.early_termination && !compositing.is_extremum()
    }

    /// Its renderer for `inputs`; a compositing mode it does not render is refused here, the
    /// rest of what it cannot do by the renderer.
    pub fn build(&self, ctx: &Context, inputs: &MethodInputs<'_>) -> Result<Box<dyn Renderer>> {
        let build = self
            .build
            .ok_or_else(|| Error::invalid(format!("method {} has no GPU renderer", self.method)))?;
        let modes = self.supports.compositing;
        if !modes.contains(&inputs.compositing) {
            let names: Vec<&str> = modes.iter().map(|m| m.name()).collect();
            return Err(Error::invalid(format!(
                "{} composites {}, not {}",
                self.method,
                names.join(", "),
                inputs.compositing.name()
            )));
        }
        if let (Some(_), BrickedVolumes::Refuses(why)) =
            (inputs.textures.0.bricks(), self.supports.bricked_volumes)
        {
            return Err(Error::invalid(format!(
                "{} cannot render a bricked volume: {why}",
                self.method
            )));
        }
        build(ctx, inputs)
    }
}

impl Method {
    /// Its row in the method table.
    pub fn row(self) -> &'static MethodRow {
        row(self)
    }
}

/// The row of `method`: the one match over methods.
pub fn row(method: Method) -> &'static MethodRow {
    match method {
        Method::Slice3d => &SLICE3D,
        Method::Slice2d => &SLICE2D,
        Method::HalfAngle => &HALF_ANGLE,
        Method::Raycast => &RAYCAST,
        Method::RaycastMultipass => &RAYCAST_MULTIPASS,
        Method::Reference => &REFERENCE,
    }
}

/// What every slicer supports; each differs in a field or two.
const SLICING: Supports = Supports {
    compositing: EVERY_MODE,
    classifications: EVERY_CLASSIFICATION,
    shading: true,
    early_termination: false,
    empty_space_skipping: false,
    jitter: false,
    stack_correction: false,
    opaque_geometry: true,
    host_depth: true,
    bricked_volumes: BrickedVolumes::Renders,
};

/// What every ray caster supports; each differs in a field or two.
const CASTING: Supports = Supports {
    early_termination: true,
    ..SLICING
};

/// A slicer's or caster's planes or rays under a lit scene: half-angle slicing, with a
/// warning.
const SHADOWED_BY_HALF_ANGLE: Shadows = Shadows::RendersWith {
    method: Method::HalfAngle,
    warns: true,
};

static SLICE3D: MethodRow = MethodRow {
    method: Method::Slice3d,
    title: "view-aligned slicing",
    kind: Kind::Slicer(Planes::ViewAligned),
    supports: SLICING,
    // With a light, view-aligned slicing is half-angle slicing.
    shadows: Shadows::RendersWith {
        method: Method::HalfAngle,
        warns: false,
    },
    builds: &[
        Derived::PreintegrationTable,
        Derived::BlendIntermediate,
        Derived::PlaneStencil,
    ],
    build: Some(|ctx, i| {
        Ok(Box::new(Slice3d::new(
            ctx,
            i.textures,
            slice_options(i),
            i.target,
        )?))
    }),
};

static SLICE2D: MethodRow = MethodRow {
    method: Method::Slice2d,
    title: "object-aligned slicing",
    kind: Kind::Slicer(Planes::ObjectAligned),
    supports: Supports {
        stack_correction: true,
        bricked_volumes: BrickedVolumes::Refuses(SLICE2D_REFUSES_BRICKS),
        ..SLICING
    },
    shadows: SHADOWED_BY_HALF_ANGLE,
    builds: &[
        Derived::PreintegrationTable,
        Derived::SliceStacks,
        Derived::BlendIntermediate,
        Derived::PlaneStencil,
    ],
    build: Some(|ctx, i| {
        let mut slicer = Slice2d::new(ctx, i.textures, slice_options(i), i.target)?;
        slicer.set_correction(i.stack_correction);
        Ok(Box::new(slicer))
    }),
};

static HALF_ANGLE: MethodRow = MethodRow {
    method: Method::HalfAngle,
    title: "half-angle slicing",
    kind: Kind::Slicer(Planes::HalfAngle),
    // It lights emission-absorption: other modes render as `unlit`.
    supports: Supports {
        compositing: &[Compositing::Under, Compositing::Over],
        classifications: &[Classification::Post, Classification::Pre],
        ..SLICING
    },
    shadows: Shadows::Casts {
        unlit: Method::Slice3d,
    },
    builds: &[Derived::LightBuffer, Derived::EyeBuffer],
    build: Some(|ctx, i| {
        let light = i
            .light
            .ok_or_else(|| Error::invalid("halfangle needs a shadow light"))?;
        Ok(Box::new(HalfAngle::new(
            ctx,
            i.textures,
            i.framebuffer,
            i.target,
            i.shading,
            light,
            i.classify,
        )?))
    }),
};

static RAYCAST: MethodRow = MethodRow {
    method: Method::Raycast,
    title: "single-pass ray casting",
    kind: Kind::Caster,
    supports: Supports {
        empty_space_skipping: true,
        jitter: true,
        ..CASTING
    },
    shadows: SHADOWED_BY_HALF_ANGLE,
    builds: &[
        Derived::PreintegrationTable,
        Derived::StepTable,
        Derived::BrickGrid,
    ],
    build: Some(|ctx, i| {
        Ok(Box::new(Raycaster::new(
            ctx,
            i.textures,
            cast_options(i),
            i.target,
        )?))
    }),
};

static RAYCAST_MULTIPASS: MethodRow = MethodRow {
    method: Method::RaycastMultipass,
    title: "multi-pass ray casting",
    kind: Kind::Caster,
    supports: Supports {
        compositing: &[Compositing::Under, Compositing::Over, Compositing::XRay],
        ..CASTING
    },
    shadows: SHADOWED_BY_HALF_ANGLE,
    builds: &[
        Derived::PreintegrationTable,
        Derived::StepTable,
        Derived::MultipassTargets,
    ],
    build: Some(|ctx, i| {
        Ok(Box::new(MultipassRaycaster::new(
            ctx,
            i.textures,
            cast_options(i),
            i.target,
            DEFAULT_STEPS_PER_PASS,
        )?))
    }),
};

static REFERENCE: MethodRow = MethodRow {
    method: Method::Reference,
    title: "the CPU reference",
    kind: Kind::Reference,
    supports: Supports {
        host_depth: false,
        ..SLICING
    },
    shadows: Shadows::Evaluates,
    builds: &[],
    build: None,
};

/// A plain slicer's options from its inputs.
fn slice_options(inputs: &MethodInputs<'_>) -> SliceOptions {
    SliceOptions {
        compositing: inputs.compositing,
        framebuffer: inputs.framebuffer,
        shading: inputs.shading,
        classify: inputs.classify,
    }
}

/// A ray caster's options from its inputs.
fn cast_options(inputs: &MethodInputs<'_>) -> CastOptions {
    CastOptions {
        compositing: inputs.compositing,
        framebuffer: inputs.framebuffer,
        shading: inputs.shading,
        empty_space_skipping: inputs.empty_space_skipping,
        classify: inputs.classify,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_method_has_its_own_row() {
        for method in Method::ALL {
            assert_eq!(row(method).method, method);
            assert_eq!(row(method).runs_on_gpu(), method != Method::Reference);
        }
    }

    #[test]
    fn what_renders_a_lit_scene_casts_shadows() {
        for method in Method::ALL {
            match row(method).shadows {
                Shadows::Casts { unlit } => {
                    assert!(!matches!(row(unlit).shadows, Shadows::Casts { .. }));
                }
                Shadows::RendersWith { method, .. } => {
                    assert!(matches!(row(method).shadows, Shadows::Casts { .. }));
                }
                Shadows::Evaluates => assert!(!row(method).runs_on_gpu()),
            }
        }
    }
}

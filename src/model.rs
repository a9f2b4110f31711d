//! The optical model's vocabulary (docs/MODEL.md): how samples composite, when the transfer
//! function classifies, how densely rays are sampled, the shading model and the shadow light,
//! and the rendering methods.
//!
//! The scene parser, the GPU renderers and the CPU reference all speak these words; this
//! module depends on none of them, so none of them depends on another for its vocabulary.

use std::str::FromStr;

use ash::vk;
use glam::DVec3;

use crate::error::{Error, Result};

/// `FromStr` and `Display` for the name-keyed enums (each has `ALL` and `name()`), with an
/// error listing the valid names.
macro_rules! named_enum {
    ($ty:ty, $what:literal) => {
        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $ty {
            type Err = $crate::error::Error;

            fn from_str(name: &str) -> $crate::error::Result<Self> {
                <$ty>::ALL
                    .into_iter()
                    .find(|v| v.name() == name)
                    .ok_or_else(|| {
                        let valid: Vec<&str> = <$ty>::ALL.iter().map(|v| v.name()).collect();
                        $crate::error::Error::invalid(format!(
                            "unknown {} `{name}` (expected one of: {})",
                            $what,
                            valid.join(", ")
                        ))
                    })
            }
        }
    };
}
pub(crate) use named_enum;

/// How samples along a ray combine into a pixel (docs/MODEL.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Compositing {
    /// Emission-absorption, front to back.
    #[default]
    Under,
    /// Emission-absorption, back to front: the same integral, so the same image.
    Over,
    /// Maximum intensity projection.
    Mip,
    /// Minimum intensity projection.
    MinIp,
    /// Attenuation only, as a radiograph.
    XRay,
}

impl Compositing {
    /// Every mode, in the order messages list them.
    pub const ALL: [Compositing; 5] = [Self::Under, Self::Over, Self::Mip, Self::MinIp, Self::XRay];

    /// The name a scene file and the command line use.
    pub fn name(self) -> &'static str {
        match self {
            Self::Under => "under",
            Self::Over => "over",
            Self::Mip => "mip",
            Self::MinIp => "minip",
            Self::XRay => "xray",
        }
    }

    /// Whether this mode evaluates the emission-absorption integral (under or over).
    pub fn is_emission_absorption(self) -> bool {
        matches!(self, Self::Under | Self::Over)
    }

    /// Whether this mode takes an extremum of `s` (MIP or MinIP).
    pub fn is_extremum(self) -> bool {
        matches!(self, Self::Mip | Self::MinIp)
    }
}

named_enum!(Compositing, "compositing");

/// When the transfer function is applied relative to reconstruction (docs/MODEL.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Classification {
    /// Interpolate the scalar, then classify (the reference).
    #[default]
    Post,
    /// Classify voxels, then interpolate RGBA.
    Pre,
    /// Look up pre-integrated segments `(s_front, s_back)`.
    PreIntegrated,
}

impl Classification {
    /// Every kind, in the order messages list them.
    pub const ALL: [Classification; 3] = [Self::Post, Self::Pre, Self::PreIntegrated];

    /// The name a scene file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Post => "post",
            Self::Pre => "pre",
            Self::PreIntegrated => "preintegrated",
        }
    }
}

named_enum!(Classification, "classification");

/// Whether a volume is kept as bricks in a pool (`volume.bricks`; docs/MODEL.md, "Bricks and
/// levels").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Bricking {
    /// Bricked only where one 3D image of the device cannot hold the volume.
    #[default]
    Auto,
    /// Always bricked.
    Always,
    /// Never bricked: a volume the device cannot hold in one image is refused.
    Never,
}

/// The scene file's value, `"auto"`, `true` or `false`, wherever it is written (the scene
/// written back, a report).
impl serde::Serialize for Bricking {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Self::Auto => serializer.serialize_str("auto"),
            Self::Always => serializer.serialize_bool(true),
            Self::Never => serializer.serialize_bool(false),
        }
    }
}

impl FromStr for Bricking {
    type Err = Error;

    /// `"auto"`, `"true"` or `"false"` (the command line's `--bricks`).
    fn from_str(word: &str) -> Result<Self> {
        match word {
            "auto" => Ok(Self::Auto),
            "true" => Ok(Self::Always),
            "false" => Ok(Self::Never),
            _ => Err(Error::invalid(format!(
                "volume.bricks `{word}` must be \"auto\", true or false"
            ))),
        }
    }
}

/// Which level of detail samples read (`render.lod`; docs/MODEL.md, "Bricks and levels").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Lod {
    /// Each sample's level from its distance to the eye (`render.lod_scale`): for now level
    /// 0 everywhere, as for a volume in one 3D image.
    #[default]
    Auto,
    /// This level everywhere: 0 is the volume, each next one halves every axis.
    Level(u32),
}

/// The scene file's value, `"auto"` or the level, wherever it is written.
impl serde::Serialize for Lod {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        match self {
            Self::Auto => serializer.serialize_str("auto"),
            Self::Level(level) => serializer.serialize_u32(*level),
        }
    }
}

/// The format pre-interpolative classification stores its classified voxels in
/// (`transfer.classified_format`): premultiplied RGBA per voxel.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum ClassifiedFormat {
    /// Half floats, 8 bytes a voxel: colours above 1 and small opacities kept.
    #[default]
    Rgba16f,
    /// 8-bit UNORM, 4 bytes a voxel: half the memory and bandwidth, colours clamped to 1
    /// (refused where the transfer function has brighter ones) and opacities in steps of 1/255.
    Rgba8,
}

impl ClassifiedFormat {
    pub const ALL: [ClassifiedFormat; 2] = [Self::Rgba16f, Self::Rgba8];

    /// The name a scene file uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgba16f => "rgba16f",
            Self::Rgba8 => "rgba8",
        }
    }

    /// Bytes per voxel.
    pub fn bytes(self) -> u64 {
        match self {
            Self::Rgba16f => 8,
            Self::Rgba8 => 4,
        }
    }

    /// A value as this format stores it (round to nearest; 8-bit values clamped to [0, 1]).
    pub fn store(self, x: f64) -> f64 {
        match self {
            Self::Rgba16f => f64::from(half::f16::from_f64(x)),
            Self::Rgba8 => (x.clamp(0.0, 1.0) * 255.0).round() / 255.0,
        }
    }
}

named_enum!(ClassifiedFormat, "classified format");

/// docs/MODEL.md §8's default sampling distance, in box units.
pub const DEFAULT_STEP: f64 = 1.0 / 256.0;

/// Sampling density along the view direction: the slicers' plane spacing, the ray casters'
/// segment length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Sampling {
    /// Distance between samples, in box units.
    Step(f64),
    /// Number of slices across the box's depth range (as seen along the slicing axis).
    Slices(u32),
}

impl Default for Sampling {
    fn default() -> Self {
        Self::Step(DEFAULT_STEP)
    }
}

impl Sampling {
    /// The sampling distance for methods that march rays through a box of half-extent `half`:
    /// the step, or for `Slices(n)` the box's diagonal divided by `n`.
    pub fn step(self, half: DVec3) -> f64 {
        match self {
            Self::Step(step) => step,
            Self::Slices(count) => 2.0 * half.length() / f64::from(count.max(1)),
        }
    }
}

/// How shading gets its gradients (docs/MODEL.md §5 defines them as central differences).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum Gradients {
    /// Six extra fetches per sample, at the sample.
    #[default]
    OnTheFly,
    /// A gradient volume computed on upload (RGBA16F: 8 bytes per voxel), one fetch per sample.
    Precomputed,
}

impl Gradients {
    pub const ALL: [Gradients; 2] = [Self::OnTheFly, Self::Precomputed];

    pub fn name(self) -> &'static str {
        match self {
            Self::OnTheFly => "on-the-fly",
            Self::Precomputed => "precomputed",
        }
    }
}

named_enum!(Gradients, "gradient source");

/// Gradients below this magnitude leave the sample unshaded (docs/MODEL.md §5).
pub const MIN_GRADIENT: f64 = 1e-6;

/// Blinn-Phong's coefficients and light (docs/MODEL.md §5), shared by the CPU reference and
/// (as GLSL in `shaders/common/shading.glsl`) the GPU renderers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadingModel {
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
    /// Unit direction towards the light; `None` is a headlight (towards the eye).
    pub towards_light: Option<DVec3>,
}

impl ShadingModel {
    /// `c' = c (ka + kd |n.l|) + ks |n.h|^p`, two-sided, with `v` towards the eye; `c` as is
    /// where the gradient is too small to define `n`.
    pub fn shade(&self, colour: DVec3, gradient: DVec3, towards_eye: DVec3) -> DVec3 {
        let magnitude = gradient.length();
        if magnitude < MIN_GRADIENT {
            return colour;
        }
        let n = -gradient / magnitude;
        let l = self.towards_light.unwrap_or(towards_eye);
        let h = (l + towards_eye).normalize_or_zero();
        let diffuse = n.dot(l).abs();
        let specular = n.dot(h).abs().powf(self.shininess);
        colour * (self.ambient + self.diffuse * diffuse) + DVec3::splat(self.specular * specular)
    }
}

/// The directional light with shadows of docs/MODEL.md §6.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShadowLight {
    /// Unit direction from the light into the scene.
    pub light_dir: DVec3,
    pub color: DVec3,
    /// The unshadowed share.
    pub ambient: f64,
}

impl ShadowLight {
    /// The colour of a sample whose colour is `colour` and that the light reaches as
    /// `arriving` (the light colour times the transmittance towards the light): with shading,
    /// the diffuse and specular terms are lit by `arriving` and `l = -light_dir`; a sample
    /// without a gradient gets `c (ambient + arriving)`, as without shading.
    pub fn light(
        &self,
        colour: DVec3,
        arriving: DVec3,
        shading: Option<(&ShadingModel, DVec3, DVec3)>,
    ) -> DVec3 {
        let unshaded = colour * (DVec3::splat(self.ambient) + arriving);
        let Some((model, gradient, towards_eye)) = shading else {
            return unshaded;
        };
        let magnitude = gradient.length();
        if magnitude < MIN_GRADIENT {
            return unshaded;
        }
        let n = -gradient / magnitude;
        let l = -self.light_dir;
        let h = (l + towards_eye).normalize_or_zero();
        let diffuse = model.diffuse * n.dot(l).abs();
        let specular = model.specular * n.dot(h).abs().powf(model.shininess);
        colour * (DVec3::splat(model.ambient) + diffuse * arriving) + specular * arriving
    }
}

/// Declares [`Method`] with its names, so that a method's name is written once beside it and
/// the one match over methods is the method table's (`render::methods`).
macro_rules! methods {
    ($($(#[$attr:meta])* $variant:ident = $name:literal,)*) => {
        /// A rendering method (`render.method`, `--method`). What each is, supports and builds
        /// is its row in the method table (`render::methods::row`).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
        pub enum Method {
            $($(#[$attr])* $variant,)*
        }

        impl Method {
            /// Every method, in the order messages list them.
            pub const ALL: [Method; [$($name),*].len()] = [$(Self::$variant),*];

            /// The name a scene file and the command line use.
            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $name,)*
                }
            }
        }
    };
}

methods! {
    /// View-aligned 3D-texture slicing.
    #[default]
    Slice3d = "slice3d",
    /// Object-aligned 2D-texture stacks.
    Slice2d = "slice2d",
    /// Half-angle slicing with volumetric shadows.
    HalfAngle = "halfangle",
    /// Single-pass ray casting.
    Raycast = "raycast",
    /// The course's multi-pass ray casting.
    RaycastMultipass = "raycast-multipass",
    /// The CPU reference, the oracle the others are measured against.
    Reference = "reference",
}

named_enum!(Method, "render method");

impl Method {
    /// Parses a method name, the error naming `key` (a scene key or a flag).
    pub fn parse_for(key: &str, name: &str) -> Result<Self> {
        Self::from_str(name.trim()).map_err(|e| Error::invalid(format!("{key}: {e}")))
    }
}

/// The colour formats a renderer blends into.
/// The default is `Rgba32F`: blending hundreds of slices into half floats loses what each
/// adds (docs/CONVENTIONS.md), and a reference implementation's default image should be exact;
/// `rgba16f` and `rgba8` are the speed trades a scene can ask for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum TargetFormat {
    Rgba8,
    Rgba16F,
    #[default]
    Rgba32F,
}

impl TargetFormat {
    pub const ALL: [Self; 3] = [Self::Rgba8, Self::Rgba16F, Self::Rgba32F];

    pub fn vk(self) -> vk::Format {
        match self {
            Self::Rgba8 => vk::Format::R8G8B8A8_UNORM,
            Self::Rgba16F => vk::Format::R16G16B16A16_SFLOAT,
            Self::Rgba32F => vk::Format::R32G32B32A32_SFLOAT,
        }
    }

    pub fn texel_bytes(self) -> u64 {
        match self {
            Self::Rgba8 => 4,
            Self::Rgba16F => 8,
            Self::Rgba32F => 16,
        }
    }

    /// Half a unit in the last place a blend into this format rounds to, and whether it is
    /// relative to the value (floats) or absolute (rgba8, of 1).
    pub fn half_ulp(self) -> (f64, bool) {
        match self {
            Self::Rgba32F => (2.0f64.powi(-24), true),
            Self::Rgba16F => (2.0f64.powi(-11), true),
            Self::Rgba8 => (0.5 / 255.0, false),
        }
    }

    /// The scene-file name (`rgba8`, `rgba16f`, `rgba32f`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgba8 => "rgba8",
            Self::Rgba16F => "rgba16f",
            Self::Rgba32F => "rgba32f",
        }
    }
}

/// The error for pre-interpolative classification with MIP or MinIP.
pub fn pre_with_extremum(compositing: Compositing) -> Error {
    Error::invalid(format!(
        "classification = \"pre\" cannot composite {}: classified voxels keep no scalar to take the extremum of (use post)",
        compositing.name()
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_unknown_names_list_the_valid_ones() {
        for method in Method::ALL {
            assert_eq!(method.name().parse::<Method>().ok(), Some(method));
        }
        for mode in Compositing::ALL {
            assert_eq!(mode.to_string().parse::<Compositing>().ok(), Some(mode));
        }
        let message = Method::parse_for("--method", "splat")
            .expect_err("unknown")
            .to_string();
        assert!(message.contains("--method") && message.contains("raycast-multipass"));
    }

    #[test]
    fn sampling_by_count_spans_the_diagonal() {
        let half = DVec3::new(0.5, 0.25, 0.5);
        assert_eq!(Sampling::Step(0.01).step(half), 0.01);
        assert_eq!(Sampling::Slices(10).step(half), 2.0 * half.length() / 10.0);
        assert_eq!(Sampling::Slices(0).step(half), 2.0 * half.length());
    }
}

//! The TOML scene file of docs/MODEL.md §8 and the command-line overrides on top of it.
//!
//! Parsing is two-stage: serde reads the text into loosely typed `Raw*` structs (every key
//! optional, numbers as TOML gives them), then [`Scene::parse`] validates each key by hand.
//! The second stage is what lets every error name its key and say what would fix it
//! ("camera.width must be between 1 and 16384, got 0") instead of a generic serde message.
//! Unknown keys are not errors: `serde_ignored` reports them and they become
//! [`Scene::warnings`], so a typo is visible without breaking an older or newer scene file.
//!
//! - [`overrides`]: the command-line overrides and the one table of their keys;
//! - `schema`: stage one, what serde reads, and toml's errors in one line;
//! - `validate`: stage two, every key checked into a [`Scene`];
//! - [`demo`]: the built-in demo scene.

pub mod demo;
pub mod overrides;
mod schema;
#[cfg(test)]
mod tests;
mod validate;
mod write;

use std::path::{Path, PathBuf};

use glam::DVec3;

use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::model::{
    named_enum, Bricking, Classification, ClassifiedFormat, Compositing, Gradients, Lod, Method,
    Sampling, ShadingModel, ShadowLight,
};
use crate::opaque::OpaqueQuad;
use crate::transfer::TransferFunction;
use crate::volume::bricks::BrickSize;
use crate::volume::synthetic::Synthetic;
use crate::volume::{Probe, Volume};
pub use demo::DEMO_SCENE;
pub use overrides::{override_key, OverrideKey, Overrides, OVERRIDE_KEYS};
use schema::{describe_toml_error, key_path, RawScene};
use validate::build;

/// The largest image side a scene or flag may ask for.
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// The largest synthetic volume side (docs/MODEL.md, "Bricks and levels": a side past the
/// device's largest 3D image renders as bricks; the voxel count stays bounded by
/// `volume::synthetic::MAX_VOXELS` while volumes are generated whole).
pub const MAX_SYNTHETIC_SIDE: u32 = 1 << 20;
/// The smallest sampling distance, in box units: below it a ray needs hundreds of thousands of
/// samples, which is a typo rather than a setting.
pub const MIN_STEP: f64 = 1e-5;
/// The largest slice count.
pub const MAX_SLICES: u32 = 100_000;
/// The error a ray caster's early termination may leave by default: half an 8-bit step.
pub const TERMINATION_ERROR: f64 = 1.0 / 510.0;
/// Default opacity at which ray casters stop a ray where no colour exceeds 1
/// ([`default_early_termination`] for a scene's own).
pub const DEFAULT_EARLY_TERMINATION: f64 = 1.0 - TERMINATION_ERROR;

/// The brightest value a ray's light can come from: the transfer function's colours, the
/// background and the opaque quads' colours, and at least 1 (alpha).
pub fn brightest(transfer: &TransferFunction, background: [f64; 3], opaque: &[OpaqueQuad]) -> f64 {
    transfer
        .points()
        .iter()
        .flat_map(|p| p.rgba[..3].to_vec())
        .chain(background)
        .chain(opaque.iter().flat_map(|q| q.color))
        .fold(1.0f64, f64::max)
}

/// The opacity at which a ray may stop without changing any channel by more than `error`: a
/// ray stopped at opacity `a` leaves out at most `1 - a` times the brightest of what lies
/// behind (the transfer function's colours, the background and the opaque quads' colours, each
/// weighted by its share of the remaining transmittance, which sum to 1), and `1 - a` of alpha.
pub fn early_termination_within(error: f64, brightest: f64) -> f64 {
    1.0 - error / brightest.max(1.0)
}

/// [`early_termination_within`] [`TERMINATION_ERROR`], the default.
pub fn default_early_termination(
    transfer: &TransferFunction,
    background: [f64; 3],
    opaque: &[OpaqueQuad],
) -> f64 {
    early_termination_within(TERMINATION_ERROR, brightest(transfer, background, opaque))
}

/// Where the volume comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum VolumeSource {
    /// A file, already resolved against the scene file's directory.
    File(PathBuf),
    /// A generated volume (docs/MODEL.md §1).
    Synthetic { kind: Synthetic, size: [u32; 3] },
}

/// The colour format of the offscreen framebuffer compositing happens in (the render
/// target's format; default rgba32f).
pub use crate::model::TargetFormat as FramebufferFormat;

named_enum!(FramebufferFormat, "framebuffer format");

/// The `[render]` table.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub method: Method,
    pub compositing: Compositing,
    pub sampling: Sampling,
    pub background: [f64; 3],
    pub framebuffer: FramebufferFormat,
    /// Rays stop once their opacity reaches this (ray casters); 1 turns termination off.
    pub early_termination: f64,
    /// Skip bricks that are empty under the transfer function (ray casters).
    pub empty_space_skipping: bool,
    /// Jitter ray starts by a seeded fraction of a step (ray casters).
    pub jitter: bool,
    /// Seed of the jitter pattern.
    pub jitter_seed: u32,
    /// Object-aligned slicing corrects each sample's opacity for the ray's length between
    /// slices (`render.slice2d_correction`, default on; off to measure what it corrects).
    pub slice2d_correction: bool,
    /// `render.tolerance` (docs/MODEL.md §8): the error accepted on every channel of 99.9 % of the
    /// pixels; `headless::accuracy::tolerance` chooses the speed settings the scene does not give.
    pub tolerance: Option<f64>,
    /// `render.lod`: the level of detail samples read.
    pub lod: Lod,
    /// `render.lod_scale`: with `lod = "auto"`, the most pixels a voxel of the level a sample
    /// reads may cover.
    pub lod_scale: f64,
    /// The keys the file or the command line gave among those defaults fill in
    /// (`early_termination`, `empty_space_skipping`, `slice2d_correction`, `step` for step or
    /// slices, `framebuffer`): [`crate::headless::unused_settings`] names them on a method that does not
    /// use them even where they repeat the default, and a tolerance leaves them as given.
    pub given: Vec<&'static str>,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            method: Method::default(),
            compositing: Compositing::Under,
            sampling: Sampling::default(),
            background: [0.0; 3],
            framebuffer: FramebufferFormat::default(),
            early_termination: DEFAULT_EARLY_TERMINATION,
            empty_space_skipping: true,
            jitter: false,
            jitter_seed: 0,
            slice2d_correction: true,
            tolerance: None,
            lod: Lod::Auto,
            lod_scale: 1.0,
            given: Vec::new(),
        }
    }
}

/// Blinn-Phong coefficients (docs/MODEL.md §5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shading {
    pub ambient: f64,
    pub diffuse: f64,
    pub specular: f64,
    pub shininess: f64,
    /// Where gradients come from.
    pub gradients: Gradients,
    /// `shading.light_dir`: from the light into the scene (box space), like
    /// `shadow.light_dir`, so the light lies towards `-light_dir`; not necessarily of unit
    /// length. `None`: a headlight, towards the eye (or the `[shadow]` light when there is one).
    pub light_dir: Option<[f64; 3]>,
}

impl Default for Shading {
    fn default() -> Self {
        Self {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.2,
            shininess: 32.0,
            gradients: Gradients::default(),
            light_dir: None,
        }
    }
}

/// A directional light with shadows (docs/MODEL.md §6).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shadow {
    /// From the light into the scene; not necessarily of unit length.
    pub light_dir: [f64; 3],
    pub light_color: [f64; 3],
    /// The unshadowed share of the light.
    pub ambient: f64,
    /// `shadow.light_resolution`: the light buffer's size; `None`: the image's.
    pub light_resolution: Option<[u32; 2]>,
}

impl From<&Shading> for ShadingModel {
    fn from(s: &Shading) -> Self {
        Self {
            ambient: s.ambient,
            diffuse: s.diffuse,
            specular: s.specular,
            shininess: s.shininess,
            // `light_dir` points from the light into the scene (docs/MODEL.md §5).
            towards_light: s.light_dir.map(|d| -DVec3::from_array(d).normalize()),
        }
    }
}

impl Shadow {
    /// The light of docs/MODEL.md §6; `None` for a zero direction (which parsing refuses).
    pub fn light(&self) -> Option<ShadowLight> {
        let dir = DVec3::from_array(self.light_dir);
        (dir.length() > 0.0).then(|| ShadowLight {
            light_dir: dir.normalize(),
            color: DVec3::from_array(self.light_color),
            ambient: self.ambient,
        })
    }
}

/// A validated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub volume: VolumeSource,
    /// `volume.window`: the raw range mapped to `[0, 1]`; `None` means the data's min and max.
    pub window: Option<[f64; 2]>,
    /// `volume.bricks`: whether the volume is kept as bricks.
    pub bricks: Bricking,
    /// `volume.brick_size`: the voxels a brick owns per side.
    pub brick_size: BrickSize,
    pub transfer: TransferFunction,
    pub classification: Classification,
    /// `transfer.classified_format`: where pre-interpolative classification stores voxels.
    pub classified_format: ClassifiedFormat,
    pub camera: Camera,
    pub render: RenderSettings,
    /// `None` when the file has no `[shading]` table.
    pub shading: Option<Shading>,
    /// `None` when the file has no `[shadow]` table.
    pub shadow: Option<Shadow>,
    /// The `[[opaque]]` quads (docs/MODEL.md §9), in the file's order.
    pub opaque: Vec<OpaqueQuad>,
    /// One line per thing in the file that was ignored (unknown keys and the like).
    pub warnings: Vec<String>,
    /// The directory relative paths were resolved against.
    pub base_dir: PathBuf,
}

/// The most bytes a scene file may have: scenes are a few KiB of TOML, and a limit keeps a
/// wrong path (a device, a volume) from being read into memory.
pub const MAX_SCENE_BYTES: u64 = 16 << 20;

/// A scene file's text: a regular file (never a device or FIFO, which are not opened) of at
/// most [`MAX_SCENE_BYTES`].
fn read_scene_text(path: &Path) -> Result<String> {
    use std::io::Read;
    let refuse = |why: String| Error::file(path, format!("cannot read the scene file: {why}"));
    let (file, len) = crate::input::open_regular(path).map_err(refuse)?;
    let too_big = || {
        refuse(format!(
            "larger than the {} MiB a scene file may be",
            MAX_SCENE_BYTES >> 20
        ))
    };
    if len > MAX_SCENE_BYTES {
        return Err(too_big());
    }
    let mut text = String::new();
    file.take(MAX_SCENE_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(|e| refuse(e.to_string()))?;
    // It may have grown since the metadata was read.
    if text.len() as u64 > MAX_SCENE_BYTES {
        return Err(too_big());
    }
    Ok(text)
}

impl Scene {
    /// Reads and parses the scene file at `path`; relative paths in it resolve against its
    /// directory.
    pub fn load(path: &Path) -> Result<Scene> {
        let text = read_scene_text(path)?;
        let base_dir = match path.parent() {
            Some(dir) if !dir.as_os_str().is_empty() => dir.to_path_buf(),
            _ => PathBuf::from("."),
        };
        Self::parse(&text, &base_dir, path)
    }

    /// Parses scene text. `base_dir` resolves relative paths; `origin` is the file named in
    /// errors.
    pub fn parse(text: &str, base_dir: &Path, origin: &Path) -> Result<Scene> {
        let mut unknown = Vec::new();
        let raw: RawScene = serde_ignored::deserialize(toml::Deserializer::new(text), |path| {
            unknown.push(key_path(&path));
        })
        .map_err(|e| Error::file(origin, describe_toml_error(&e, text)))?;
        let mut warnings = unknown
            .iter()
            .map(|key| format!("unknown key `{key}` (ignored)"))
            .collect();
        build(raw, base_dir, &mut warnings)
            .map(|mut scene| {
                scene.warnings = warnings;
                scene
            })
            .map_err(|message| {
                // A key under the wrong table (`transfer = 5` after `[volume]` is
                // `volume.transfer`) is often why something is missing.
                let shown: Vec<String> = unknown.iter().take(4).map(|k| format!("`{k}`")).collect();
                let more = if unknown.len() > shown.len() {
                    ", ..."
                } else {
                    ""
                };
                let hint = if shown.is_empty() {
                    String::new()
                } else {
                    format!(" (unknown keys, ignored: {}{more})", shown.join(", "))
                };
                Error::file(origin, message + &hint)
            })
    }

    /// Reads or generates the scene's volume, with the scene's window applied.
    pub fn load_volume(&self) -> Result<Volume> {
        self.load_volume_with_warnings().map(|(volume, _)| volume)
    }

    /// The classified volume's format where the scene classifies before interpolation
    /// (`transfer.classification = "pre"`, docs/MODEL.md §3); `None` otherwise. Refused: pre
    /// with MIP or MinIP (no scalar is left to take the extremum of), and an `rgba8` classified
    /// volume for a transfer function with colours above 1 (it would clamp them).
    pub fn pre_classification(&self) -> Result<Option<ClassifiedFormat>> {
        if self.classification != Classification::Pre {
            return Ok(None);
        }
        if self.render.compositing.is_extremum() {
            return Err(crate::model::pre_with_extremum(self.render.compositing));
        }
        let brightest = self
            .transfer
            .points()
            .iter()
            .flat_map(|p| [p.rgba[0], p.rgba[1], p.rgba[2]])
            .fold(0.0f64, f64::max);
        if self.classified_format == ClassifiedFormat::Rgba8 && brightest > 1.0 {
            return Err(Error::invalid(format!(
                "transfer.classified_format = \"rgba8\" cannot hold the transfer function's colour {brightest} (above 1): use rgba16f"
            )));
        }
        Ok(Some(self.classified_format))
    }

    /// What the scene's volume will be, from its file's header or its synthetic size, without
    /// reading or generating it.
    pub fn probe_volume(&self) -> Result<Probe> {
        match &self.volume {
            VolumeSource::File(path) => crate::volume::probe(path),
            VolumeSource::Synthetic { size, .. } => Ok(Probe {
                dims: *size,
                stored: crate::volume::raw::SampleType::F32,
                scaling: None,
                files: Vec::new(),
            }),
        }
    }

    /// The files a render of this scene reads, which no output may overwrite: the scene file
    /// itself (`scene_path`, none for the built-in demo) and the volume's files in `probe`.
    pub fn input_files(scene_path: Option<&Path>, probe: &Probe) -> Vec<PathBuf> {
        scene_path
            .map(Path::to_path_buf)
            .into_iter()
            .chain(probe.files.iter().cloned())
            .collect()
    }

    /// [`Self::load_volume`], with what the reader warns about (4-D files, non-finite voxels,
    /// precision lost in conversion); each warning names the file.
    pub fn load_volume_with_warnings(&self) -> Result<(Volume, Vec<String>)> {
        let (volume, warnings) = match &self.volume {
            VolumeSource::File(path) => crate::volume::open_with_warnings(path)?,
            VolumeSource::Synthetic { kind, size } => (
                crate::volume::synthetic::generate(*kind, *size)?,
                Vec::new(),
            ),
        };
        let volume = match self.window {
            Some(window) => volume.with_window(window)?,
            None => volume,
        };
        Ok((volume, warnings))
    }

    /// The built-in demo ([`DEMO_SCENE`]): a 64³ Marschner-Lobb volume seen at an oblique angle,
    /// 512x512, slice3d, under, step 1/256. Relative paths resolve against `.`.
    ///
    /// It goes through the same parser as a file, so it cannot drift out of what files accept;
    /// the error case is therefore unreachable in practice (a unit test parses it).
    pub fn demo() -> Result<Scene> {
        Self::parse(
            DEMO_SCENE,
            Path::new("."),
            Path::new("<built-in demo scene>"),
        )
    }
}

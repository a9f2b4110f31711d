//! The TOML scene file of docs/MODEL.md §8 and the command-line overrides on top of it.
//!
//! Parsing is two-stage: serde reads the text into loosely typed `Raw*` structs (every key
//! optional, numbers as TOML gives them), then [`Scene::parse`] validates each key by hand.
//! The second stage is what lets every error name its key and say what would fix it
//! ("camera.width must be between 1 and 16384, got 0") instead of a generic serde message.
//! Unknown keys are not errors: `serde_ignored` reports them and they become
//! [`Scene::warnings`], so a typo is visible without breaking an older or newer scene file.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use glam::DVec3;
use serde::Deserialize;

use crate::camera::{Camera, Projection};
use crate::error::{Error, Result};
use crate::model::{
    named_enum, Classification, ClassifiedFormat, Compositing, Gradients, Method, Sampling,
    ShadingModel, ShadowLight,
};
use crate::opaque::OpaqueQuad;
use crate::transfer::{TransferFunction, DEFAULT_OPACITY_UNIT};
use crate::volume::synthetic::{Synthetic, MAX_VOXELS};
use crate::volume::{Probe, Volume};
use crate::vulkan::Context;

/// The largest image side a scene or flag may ask for.
pub const MAX_IMAGE_SIDE: u32 = 16384;
/// The largest synthetic volume side.
pub const MAX_SYNTHETIC_SIDE: u32 = 4096;
/// The smallest sampling distance, in box units: below it a ray needs hundreds of thousands of
/// samples, which is a typo rather than a setting.
pub const MIN_STEP: f64 = 1e-5;
/// The largest slice count.
pub const MAX_SLICES: u32 = 100_000;
/// Default opacity at which ray casters stop a ray.
pub const DEFAULT_EARLY_TERMINATION: f64 = 0.99;

/// The built-in demo scene ([`Scene::demo`]), as a scene file would write it.
pub const DEMO_SCENE: &str = r#"# dvr's built-in demo: the Marschner-Lobb test signal (its 64^3 sampling aliases, which
# is what it is for), with soft layers around s = 0.5 (amber) and s = 0.75 (pale blue).
[volume]
synthetic = "marschner-lobb"
size = [64, 64, 64]

[transfer]
points = [
  [0.00, 0.00, 0.00, 0.00, 0.000],
  [0.40, 0.10, 0.20, 0.50, 0.000],
  [0.47, 0.30, 0.30, 0.60, 0.004],
  [0.50, 1.00, 0.55, 0.10, 0.080],
  [0.53, 1.00, 0.80, 0.40, 0.004],
  [0.68, 0.20, 0.40, 0.90, 0.000],
  [0.75, 0.55, 0.80, 1.00, 0.060],
  [0.82, 0.30, 0.50, 1.00, 0.000],
  [1.00, 0.30, 0.50, 1.00, 0.000],
]
opacity_unit = 0.00390625
classification = "post"

[camera]
eye = [1.6, 1.1, 1.9]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 30.0
width = 512
height = 512

[render]
method = "slice3d"
compositing = "under"
step = 0.00390625
background = [0.0, 0.0, 0.0]
framebuffer = "rgba16f"
"#;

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
pub use crate::target::TargetFormat as FramebufferFormat;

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

/// Command-line flags that replace the scene's keys of the same name.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    pub method: Option<String>,
    pub compositing: Option<String>,
    pub step: Option<f64>,
    pub slices: Option<u32>,
    pub framebuffer: Option<String>,
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub early_termination: Option<f64>,
    pub empty_space_skipping: Option<bool>,
    pub jitter: Option<bool>,
    /// `transfer.classification`.
    pub classification: Option<String>,
}

/// A validated scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub volume: VolumeSource,
    /// `volume.window`: the raw range mapped to `[0, 1]`; `None` means the data's min and max.
    pub window: Option<[f64; 2]>,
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
    let meta = std::fs::metadata(path).map_err(|e| refuse(e.to_string()))?;
    if !meta.is_file() {
        return Err(refuse("not a regular file".into()));
    }
    let too_big = || {
        refuse(format!(
            "larger than the {} MiB a scene file may be",
            MAX_SCENE_BYTES >> 20
        ))
    };
    if meta.len() > MAX_SCENE_BYTES {
        return Err(too_big());
    }
    let mut text = String::new();
    std::fs::File::open(path)
        .map_err(|e| refuse(e.to_string()))?
        .take(MAX_SCENE_BYTES + 1)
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
            .into_iter()
            .map(|key| format!("unknown key `{key}` (ignored)"))
            .collect();
        build(raw, base_dir, &mut warnings)
            .map(|mut scene| {
                scene.warnings = warnings;
                scene
            })
            .map_err(|message| Error::file(origin, message))
    }

    /// Applies command-line flags. `--step` replaces the scene's slices and vice versa; giving
    /// both is an error. Errors name the flag.
    pub fn apply(&mut self, o: &Overrides) -> Result<()> {
        if o.step.is_some() && o.slices.is_some() {
            return Err(Error::invalid(
                "--step and --slices are alternatives: give only one",
            ));
        }
        // Validate everything before changing anything, so a failed apply leaves the scene as
        // it was.
        let mut next = self.render.clone();
        let mut camera = self.camera;
        let classification = match &o.classification {
            Some(name) => parse_named("--classification", name).map_err(Error::Invalid)?,
            None => self.classification,
        };
        if let Some(method) = &o.method {
            next.method = Method::parse_for("--method", method)?;
        }
        if let Some(name) = &o.compositing {
            next.compositing = parse_named("--compositing", name).map_err(Error::Invalid)?;
        }
        if let Some(step) = o.step {
            next.sampling = Sampling::Step(check_step("--step", step).map_err(Error::Invalid)?);
        }
        if let Some(slices) = o.slices {
            next.sampling = Sampling::Slices(
                check_count("--slices", i64::from(slices), MAX_SLICES).map_err(Error::Invalid)?,
            );
        }
        if let Some(name) = &o.framebuffer {
            next.framebuffer = parse_named("--framebuffer", name).map_err(Error::Invalid)?;
        }
        if let Some(value) = o.early_termination {
            next.early_termination =
                check_termination("--early-termination", value).map_err(Error::Invalid)?;
        }
        if let Some(on) = o.empty_space_skipping {
            next.empty_space_skipping = on;
        }
        if let Some(on) = o.jitter {
            next.jitter = on;
        }
        if let Some(width) = o.width {
            camera.width =
                check_count("--width", i64::from(width), MAX_IMAGE_SIDE).map_err(Error::Invalid)?;
        }
        if let Some(height) = o.height {
            camera.height = check_count("--height", i64::from(height), MAX_IMAGE_SIDE)
                .map_err(Error::Invalid)?;
        }
        camera.validate()?;
        self.render = next;
        self.camera = camera;
        self.classification = classification;
        Ok(())
    }

    /// Reads or generates the scene's volume, with the scene's window applied.
    pub fn load_volume(&self) -> Result<Volume> {
        self.load_volume_with_warnings().map(|(volume, _)| volume)
    }

    /// One line per setting the scene's method will not honour, so none is dropped without a
    /// word (`dvr render`, `bench` and `sweep` print them as warnings): pre-integration with
    /// shadows (not built for half-angle slicing yet: post renders, the integral it
    /// approximates) or with an extremum (which has no segments), a classified format without
    /// pre-interpolative classification, and the ray casters' early termination and jitter
    /// on methods that have neither. A setting counts as given when it differs from its
    /// default.
    pub fn unused_settings(&self) -> Vec<String> {
        let method = self.render.method;
        let mut unused = Vec::new();
        let integrates = matches!(
            method,
            Method::Raycast | Method::RaycastMultipass | Method::Slice3d | Method::Slice2d
        ) && self.shadow.is_none();
        if self.classification == Classification::PreIntegrated {
            let compositing = self.render.compositing;
            if compositing.is_extremum() {
                unused.push(format!(
                    "transfer.classification = \"preintegrated\": {} has no segments to integrate and classifies the extremum as post",
                    compositing.name()
                ));
            } else if !integrates && method != Method::Reference {
                unused.push(format!(
                    "transfer.classification = \"preintegrated\" is not built for half-angle slicing yet: {method} with shadows renders post-interpolative classification, the integral pre-integration approximates"
                ));
            }
        }
        if self.classified_format != ClassifiedFormat::default()
            && self.classification != Classification::Pre
        {
            unused.push(format!(
                "transfer.classified_format = \"{}\" is used only with classification = \"pre\"",
                self.classified_format.name()
            ));
        }
        let slicer = matches!(
            method,
            Method::Slice3d | Method::Slice2d | Method::HalfAngle
        );
        if slicer && self.render.early_termination != DEFAULT_EARLY_TERMINATION {
            unused.push(format!(
                "render.early_termination is a ray caster's setting: {method} composites every slice"
            ));
        }
        if self.render.jitter && (slicer || method == Method::RaycastMultipass) {
            unused.push(format!(
                "render.jitter is the single-pass ray caster's setting: {method} does not jitter"
            ));
        }
        unused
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
            return Err(crate::reference::pre_with_extremum(self.render.compositing));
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

    /// [`Self::load_volume_with_warnings`], after refusing from the header alone (or the
    /// synthetic size) a volume that `ctx`'s device cannot hold: larger than
    /// `maxImageDimension3D` or its memory. Nothing is read or generated before that check.
    pub fn load_volume_for(&self, ctx: Option<&Context>) -> Result<(Volume, Vec<String>)> {
        if let Some(ctx) = ctx {
            let probe = self.probe_volume()?;
            crate::volume::texture::check_device_can_hold(
                ctx,
                probe.dims,
                &probe.smallest_encoding(),
            )
            .map_err(|e| match &self.volume {
                VolumeSource::File(path) => Error::file(path, e),
                VolumeSource::Synthetic { .. } => e,
            })?;
        }
        self.load_volume_with_warnings()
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

// ---------------------------------------------------------------------------------------------
// Stage one: what serde reads. Every key is optional so that stage two can say which is missing.

#[derive(Deserialize)]
struct RawScene {
    volume: Option<RawVolume>,
    transfer: Option<RawTransfer>,
    camera: Option<RawCamera>,
    render: Option<RawRender>,
    shading: Option<RawShading>,
    shadow: Option<RawShadow>,
    opaque: Option<Vec<RawOpaque>>,
}

#[derive(Deserialize)]
struct RawOpaque {
    corners: Option<Vec<Vec<f64>>>,
    color: Option<Vec<f64>>,
}

#[derive(Deserialize)]
struct RawVolume {
    path: Option<String>,
    synthetic: Option<String>,
    size: Option<Vec<i64>>,
    window: Option<Vec<f64>>,
}

#[derive(Deserialize)]
struct RawTransfer {
    points: Option<Vec<Vec<f64>>>,
    opacity_unit: Option<f64>,
    classification: Option<String>,
    classified_format: Option<String>,
}

#[derive(Deserialize, Default)]
struct RawCamera {
    eye: Option<Vec<f64>>,
    target: Option<Vec<f64>>,
    up: Option<Vec<f64>>,
    projection: Option<String>,
    fov_y: Option<f64>,
    ortho_height: Option<f64>,
    width: Option<i64>,
    height: Option<i64>,
}

#[derive(Deserialize)]
struct RawRender {
    method: Option<String>,
    compositing: Option<String>,
    step: Option<f64>,
    slices: Option<i64>,
    background: Option<Vec<f64>>,
    framebuffer: Option<String>,
    early_termination: Option<f64>,
    empty_space_skipping: Option<bool>,
    jitter: Option<bool>,
    jitter_seed: Option<i64>,
}

#[derive(Deserialize)]
struct RawShading {
    ambient: Option<f64>,
    diffuse: Option<f64>,
    specular: Option<f64>,
    shininess: Option<f64>,
    gradients: Option<String>,
    light_dir: Option<Vec<f64>>,
}

#[derive(Deserialize)]
struct RawShadow {
    light_dir: Option<Vec<f64>>,
    light_color: Option<Vec<f64>>,
    light_resolution: Option<Vec<i64>>,
    ambient: Option<f64>,
}

/// `render.foo`, `transfer.points[3]`: the dotted key path of an ignored value.
fn key_path(path: &serde_ignored::Path) -> String {
    fn walk(path: &serde_ignored::Path, out: &mut String) {
        use serde_ignored::Path as P;
        match path {
            P::Root => {}
            P::Seq { parent, index } => {
                walk(parent, out);
                out.push_str(&format!("[{index}]"));
            }
            P::Map { parent, key } => {
                walk(parent, out);
                if !out.is_empty() {
                    out.push('.');
                }
                out.push_str(key);
            }
            // Option and newtype layers are serde's, not the file's.
            P::Some { parent } | P::NewtypeStruct { parent } | P::NewtypeVariant { parent } => {
                walk(parent, out)
            }
        }
    }
    let mut out = String::new();
    walk(path, &mut out);
    out
}

/// One line: "line L, column C: what toml said" (toml's own rendering spans several lines).
fn describe_toml_error(error: &toml::de::Error, text: &str) -> String {
    let message = error
        .message()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ");
    let message = friendly_types(&message);
    let Some(span) = error.span() else {
        return message;
    };
    let start = span.start.min(text.len());
    let before = text.get(..start).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before[line_start..].chars().count() + 1;
    // Quote the offending line: for type errors it is what names the key.
    let content = text[line_start..].lines().next().unwrap_or("").trim();
    if content.is_empty() {
        format!("line {line}, column {column}: {message}")
    } else {
        let content: String = if content.chars().count() > 60 {
            content.chars().take(57).chain("...".chars()).collect()
        } else {
            content.to_owned()
        };
        format!("line {line}, column {column}: {message} (in `{content}`)")
    }
}

/// Replaces serde's Rust type names in `message` with TOML's words.
fn friendly_types(message: &str) -> String {
    const NAMES: [(&str, &str); 12] = [
        ("expected i64", "expected an integer"),
        ("expected f64", "expected a number"),
        ("expected a sequence", "expected an array"),
        ("expected struct RawScene", "expected a table"),
        ("expected struct RawVolume", "expected a table"),
        ("expected struct RawTransfer", "expected a table"),
        ("expected struct RawCamera", "expected a table"),
        ("expected struct RawRender", "expected a table"),
        ("expected struct RawShading", "expected a table"),
        ("expected struct RawShadow", "expected a table"),
        ("expected struct RawOpaque", "expected a table"),
        ("invalid type: sequence", "invalid type: array"),
    ];
    NAMES
        .iter()
        .fold(message.to_owned(), |m, (from, to)| m.replace(from, to))
}

// ---------------------------------------------------------------------------------------------
// Stage two: validation. Errors are plain messages here; `parse` attaches the file.

type Check<T> = std::result::Result<T, String>;

fn build(raw: RawScene, base_dir: &Path, warnings: &mut Vec<String>) -> Check<Scene> {
    let (volume, window) = build_volume(raw.volume, base_dir, warnings)?;
    let (transfer, classification, classified_format) = build_transfer(raw.transfer)?;
    let camera = build_camera(raw.camera, warnings)?;
    let render = build_render(raw.render)?;
    let mut shading = raw.shading.map(build_shading).transpose()?;
    let shadow = raw.shadow.map(build_shadow).transpose()?;
    if let (Some(shading), Some(shadow)) = (&mut shading, &shadow) {
        one_light(shading, shadow)?;
    }
    let opaque = raw
        .opaque
        .unwrap_or_default()
        .into_iter()
        .enumerate()
        .map(|(index, quad)| build_opaque(index, quad))
        .collect::<Check<Vec<_>>>()?;
    Ok(Scene {
        volume,
        window,
        transfer,
        classification,
        classified_format,
        camera,
        render,
        shading,
        shadow,
        opaque,
        warnings: Vec::new(),
        base_dir: base_dir.to_path_buf(),
    })
}

fn build_volume(
    raw: Option<RawVolume>,
    base_dir: &Path,
    warnings: &mut Vec<String>,
) -> Check<(VolumeSource, Option<[f64; 2]>)> {
    let names = Synthetic::ALL.map(Synthetic::name).join(", ");
    let raw = raw.ok_or_else(|| {
        format!("missing [volume] table: give `path` (a volume file) or `synthetic` ({names})")
    })?;
    let source = match (raw.path, raw.synthetic) {
        (Some(_), Some(_)) => {
            return Err("volume: give exactly one of `path` or `synthetic`, not both".to_owned())
        }
        (None, None) => {
            return Err(format!(
                "volume needs `path` (a volume file) or `synthetic` ({names})"
            ))
        }
        (Some(path), None) => {
            if path.trim().is_empty() {
                return Err("volume.path must not be empty".to_owned());
            }
            if raw.size.is_some() {
                return Err(
                    "volume.size only applies to synthetic volumes (a file has its own dims)"
                        .to_owned(),
                );
            }
            // Path::join keeps an absolute path as it is.
            VolumeSource::File(base_dir.join(path))
        }
        (None, Some(name)) => VolumeSource::Synthetic {
            kind: parse_named("volume.synthetic", &name)?,
            size: match raw.size {
                Some(size) => check_size(&size)?,
                None => [64; 3],
            },
        },
    };
    let mut window = match raw.window {
        Some(w) => {
            let [lo, hi] = <[f64; 2]>::try_from(w.as_slice()).map_err(|_| {
                format!(
                    "volume.window must be two numbers [lo, hi], it has {}",
                    w.len()
                )
            })?;
            if !(lo.is_finite() && hi.is_finite()) {
                return Err(format!(
                    "volume.window [{lo}, {hi}] must be two finite numbers"
                ));
            }
            Some([lo, hi])
        }
        None => None,
    };
    if window.is_some() && matches!(source, VolumeSource::Synthetic { .. }) {
        warnings.push(
            "volume.window is ignored for a synthetic volume (its window is fixed to [0, 1])"
                .to_owned(),
        );
        window = None;
    }
    Ok((source, window))
}

fn check_size(size: &[i64]) -> Check<[u32; 3]> {
    if size.len() != 3 {
        return Err(format!(
            "volume.size must be three integers [nx, ny, nz], it has {}",
            size.len()
        ));
    }
    let mut dims = [0u32; 3];
    for (axis, &n) in size.iter().enumerate() {
        dims[axis] = check_count(&format!("volume.size[{axis}]"), n, MAX_SYNTHETIC_SIDE)?;
    }
    let voxels: u64 = dims.iter().map(|&n| u64::from(n)).product();
    if voxels > MAX_VOXELS {
        return Err(format!(
            "volume.size {dims:?} has {voxels} voxels, more than the {MAX_VOXELS} a synthetic volume may have"
        ));
    }
    Ok(dims)
}

fn build_transfer(
    raw: Option<RawTransfer>,
) -> Check<(TransferFunction, Classification, ClassifiedFormat)> {
    const NEED_POINTS: &str = "transfer.points is required: a list of [x, r, g, b, a] rows";
    let raw = raw.ok_or_else(|| format!("missing [transfer] table; {NEED_POINTS}"))?;
    let rows = raw.points.ok_or_else(|| NEED_POINTS.to_owned())?;
    if rows.is_empty() {
        return Err("transfer.points must have at least one [x, r, g, b, a] row".to_owned());
    }
    let mut points = Vec::with_capacity(rows.len());
    for (index, row) in rows.iter().enumerate() {
        let key = format!("transfer.points[{index}]");
        let point = <[f64; 5]>::try_from(row.as_slice()).map_err(|_| {
            format!(
                "{key} must have 5 numbers [x, r, g, b, a], it has {}",
                row.len()
            )
        })?;
        if point.iter().any(|v| !v.is_finite()) {
            return Err(format!("{key} contains a non-finite number"));
        }
        let [x, r, g, b, a] = point;
        if !(0.0..=1.0).contains(&x) || !(0.0..=1.0).contains(&a) {
            return Err(format!("{key}: x and a must lie in [0, 1]"));
        }
        if [r, g, b].iter().any(|&c| c < 0.0) {
            return Err(format!(
                "{key}: r, g and b must not be negative (they may exceed 1)"
            ));
        }
        if let Some(previous) = points.last().map(|p: &[f64; 5]| p[0]) {
            if point[0] < previous {
                return Err(format!(
                    "{key}: x values must be sorted (x = {} comes after {previous})",
                    point[0]
                ));
            }
        }
        points.push(point);
    }
    let unit = match raw.opacity_unit {
        Some(u) if !(u > 0.0 && u.is_finite()) => {
            return Err(format!(
                "transfer.opacity_unit must be positive and finite, got {u}"
            ))
        }
        Some(u) => u,
        None => DEFAULT_OPACITY_UNIT,
    };
    let classification = match raw.classification {
        Some(name) => parse_named("transfer.classification", &name)?,
        None => Classification::Post,
    };
    let classified_format = match raw.classified_format {
        Some(name) => parse_named("transfer.classified_format", &name)?,
        None => ClassifiedFormat::default(),
    };
    // The checks above cover TransferFunction's; this maps any it adds later.
    let tf = TransferFunction::from_rows(&points, unit).map_err(|e| format!("transfer: {e}"))?;
    Ok((tf, classification, classified_format))
}

fn build_camera(raw: Option<RawCamera>, warnings: &mut Vec<String>) -> Check<Camera> {
    let raw = raw.unwrap_or_default();
    let vec3_or = |key: &str, v: Option<Vec<f64>>, default: DVec3| match v {
        Some(v) => vec3(key, &v).map(DVec3::from_array),
        None => Ok(default),
    };
    let eye = vec3_or("camera.eye", raw.eye, DVec3::new(0.0, 0.0, 2.5))?;
    let target = vec3_or("camera.target", raw.target, DVec3::ZERO)?;
    let up = vec3_or("camera.up", raw.up, DVec3::Y)?;
    let orthographic = match raw.projection.as_deref() {
        None | Some("perspective") => false,
        Some("orthographic") => true,
        Some(other) => {
            return Err(format!(
                "camera.projection: unknown projection `{other}` (expected one of: perspective, orthographic)"
            ))
        }
    };
    let projection = if orthographic {
        if raw.fov_y.is_some() {
            warnings.push("camera.fov_y is ignored by an orthographic camera".to_owned());
        }
        let height = raw.ortho_height.unwrap_or(1.2);
        if !(height > 0.0 && height.is_finite()) {
            return Err(format!(
                "camera.ortho_height must be positive and finite, got {height}"
            ));
        }
        Projection::Orthographic { height }
    } else {
        if raw.ortho_height.is_some() {
            warnings.push(
                "camera.ortho_height is ignored by a perspective camera (set projection = \"orthographic\")"
                    .to_owned(),
            );
        }
        let fov_y = raw.fov_y.unwrap_or(30.0);
        if !(fov_y > 0.0 && fov_y < 180.0) {
            return Err(format!(
                "camera.fov_y must be between 0 and 180 degrees (exclusive), got {fov_y}"
            ));
        }
        Projection::Perspective { fov_y }
    };
    let width = check_count("camera.width", raw.width.unwrap_or(256), MAX_IMAGE_SIDE)?;
    let height = check_count("camera.height", raw.height.unwrap_or(256), MAX_IMAGE_SIDE)?;
    let camera = Camera {
        eye,
        target,
        up,
        projection,
        width,
        height,
    };
    camera.validate().map_err(|e| e.to_string())?;
    Ok(camera)
}

fn build_render(raw: Option<RawRender>) -> Check<RenderSettings> {
    let defaults = RenderSettings::default();
    let Some(raw) = raw else {
        return Ok(defaults);
    };
    let sampling = match (raw.step, raw.slices) {
        (Some(_), Some(_)) => {
            return Err("render.step and render.slices are alternatives: give only one".to_owned())
        }
        (Some(step), None) => Sampling::Step(check_step("render.step", step)?),
        (None, Some(slices)) => Sampling::Slices(check_count("render.slices", slices, MAX_SLICES)?),
        (None, None) => defaults.sampling,
    };
    Ok(RenderSettings {
        method: match raw.method {
            Some(method) => parse_named("render.method", method.trim())?,
            None => defaults.method,
        },
        compositing: match raw.compositing {
            Some(name) => parse_named("render.compositing", &name)?,
            None => defaults.compositing,
        },
        sampling,
        background: match raw.background {
            Some(bg) => vec3("render.background", &bg)?,
            None => defaults.background,
        },
        framebuffer: match raw.framebuffer {
            Some(name) => parse_named("render.framebuffer", &name)?,
            None => defaults.framebuffer,
        },
        early_termination: match raw.early_termination {
            Some(v) => check_termination("render.early_termination", v)?,
            None => defaults.early_termination,
        },
        empty_space_skipping: raw
            .empty_space_skipping
            .unwrap_or(defaults.empty_space_skipping),
        jitter: raw.jitter.unwrap_or(defaults.jitter),
        jitter_seed: match raw.jitter_seed {
            Some(seed) => u32::try_from(seed).map_err(|_| {
                format!(
                    "render.jitter_seed must lie in [0, {}], got {seed}",
                    u32::MAX
                )
            })?,
            None => defaults.jitter_seed,
        },
    })
}

fn build_shading(raw: RawShading) -> Check<Shading> {
    let d = Shading::default();
    Ok(Shading {
        ambient: non_negative("shading.ambient", raw.ambient.unwrap_or(d.ambient))?,
        diffuse: non_negative("shading.diffuse", raw.diffuse.unwrap_or(d.diffuse))?,
        specular: non_negative("shading.specular", raw.specular.unwrap_or(d.specular))?,
        shininess: non_negative("shading.shininess", raw.shininess.unwrap_or(d.shininess))?,
        gradients: match raw.gradients {
            Some(name) => parse_named("shading.gradients", &name)?,
            None => d.gradients,
        },
        light_dir: match raw.light_dir {
            Some(v) => {
                let v = vec3("shading.light_dir", &v)?;
                if DVec3::from_array(v).length() < 1e-12 {
                    return Err("shading.light_dir must not be the zero vector".to_owned());
                }
                Some(v)
            }
            None => None,
        },
    })
}

/// With a `[shadow]` table its light is the scene's one light (docs/MODEL.md §5): an absent
/// `shading.light_dir` becomes the shadow's, and a different direction is an error.
fn one_light(shading: &mut Shading, shadow: &Shadow) -> Check<()> {
    let shadow_dir = DVec3::from_array(shadow.light_dir).normalize();
    match shading.light_dir {
        None => shading.light_dir = Some(shadow.light_dir),
        Some(dir) if DVec3::from_array(dir).normalize().abs_diff_eq(shadow_dir, 1e-9) => {}
        Some(dir) => {
            return Err(format!(
                "shading.light_dir {dir:?} differs from shadow.light_dir {:?}: with a [shadow] \
                 table its light is the light; give the same direction or leave shading.light_dir out",
                shadow.light_dir
            ))
        }
    }
    Ok(())
}

/// `opaque[index]`: four corners in order around a planar convex quad, and its colour.
fn build_opaque(index: usize, raw: RawOpaque) -> Check<OpaqueQuad> {
    let key = format!("opaque[{index}]");
    let rows = raw.corners.ok_or_else(|| {
        format!("{key}.corners is required: four [x, y, z] corners in order around the quad")
    })?;
    if rows.len() != 4 {
        return Err(format!(
            "{key}.corners must be four [x, y, z] corners, it has {}",
            rows.len()
        ));
    }
    let mut corners = [DVec3::ZERO; 4];
    for (i, row) in rows.iter().enumerate() {
        corners[i] = DVec3::from_array(vec3(&format!("{key}.corners[{i}]"), row)?);
    }
    let color = match raw.color {
        Some(c) => vec3(&format!("{key}.color"), &c)?,
        None => return Err(format!("{key}.color is required: [r, g, b]")),
    };
    OpaqueQuad::new(corners, color).map_err(|e| format!("{key}: {e}"))
}

fn build_shadow(raw: RawShadow) -> Check<Shadow> {
    let light_dir = raw
        .light_dir
        .ok_or_else(|| "shadow.light_dir is required: the direction the light shines in, e.g. [-1.0, -1.0, -1.0]".to_owned())?;
    let light_dir = vec3("shadow.light_dir", &light_dir)?;
    if DVec3::from_array(light_dir).length() < 1e-12 {
        return Err("shadow.light_dir must not be the zero vector".to_owned());
    }
    let light_color = match raw.light_color {
        Some(c) => vec3("shadow.light_color", &c)?,
        None => [1.0; 3],
    };
    if light_color.iter().any(|&c| c < 0.0) {
        return Err(format!(
            "shadow.light_color {light_color:?} must not be negative"
        ));
    }
    Ok(Shadow {
        light_dir,
        light_color,
        ambient: non_negative("shadow.ambient", raw.ambient.unwrap_or(0.2))?,
        light_resolution: match raw.light_resolution {
            Some(size) => {
                let [w, h] = <[i64; 2]>::try_from(size.as_slice()).map_err(|_| {
                    format!(
                        "shadow.light_resolution must be [width, height], it has {} numbers",
                        size.len()
                    )
                })?;
                Some([
                    check_count("shadow.light_resolution[0]", w, MAX_IMAGE_SIDE)?,
                    check_count("shadow.light_resolution[1]", h, MAX_IMAGE_SIDE)?,
                ])
            }
            None => None,
        },
    })
}

// ---------------------------------------------------------------------------------------------
// Shared checks; `key` is a scene key or a command-line flag.

fn vec3(key: &str, v: &[f64]) -> Check<[f64; 3]> {
    let v = <[f64; 3]>::try_from(v)
        .map_err(|_| format!("{key} must be three numbers [x, y, z], it has {}", v.len()))?;
    if v.iter().any(|c| !c.is_finite()) {
        return Err(format!("{key} {v:?} must be finite"));
    }
    Ok(v)
}

fn non_negative(key: &str, v: f64) -> Check<f64> {
    if v >= 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(format!("{key} must be non-negative and finite, got {v}"))
    }
}

fn check_count(key: &str, n: i64, max: u32) -> Check<u32> {
    match u32::try_from(n) {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!("{key} must be between 1 and {max}, got {n}")),
    }
}

fn check_step(key: &str, step: f64) -> Check<f64> {
    if step.is_finite() && step >= MIN_STEP {
        Ok(step)
    } else {
        Err(format!(
            "{key} must be a finite distance of at least {MIN_STEP} box units, got {step}"
        ))
    }
}

/// An early-termination opacity: in (0, 1], 1 meaning off.
fn check_termination(key: &str, value: f64) -> Check<f64> {
    if value.is_finite() && value > 0.0 && value <= 1.0 {
        Ok(value)
    } else {
        Err(format!(
            "{key} must lie in (0, 1] (1 turns it off), got {value}"
        ))
    }
}

/// Parses a name-keyed enum, prefixing its error with the key.
fn parse_named<T: FromStr<Err = Error>>(key: &str, name: &str) -> Check<T> {
    name.parse().map_err(|e: Error| format!("{key}: {e}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    const SPEC_EXAMPLE: &str = r#"
[volume]
path = "head.nii.gz"
window = [0.0, 255.0]

[transfer]
points = [[0.0, 0,0,0, 0.0], [0.4, 1.0,0.8,0.6, 0.05], [1.0, 1,1,1, 0.5]]
opacity_unit = 0.00390625
classification = "post"

[camera]
eye = [0.0, 0.0, 2.5]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 30.0
width = 256
height = 256

[render]
method = "slice3d"
compositing = "under"
step = 0.00390625
background = [0.0, 0.0, 0.0]
framebuffer = "rgba16f"

[shading]
ambient = 0.3
diffuse = 0.7
specular = 0.2
shininess = 32.0

[shadow]
light_dir = [-1.0, -1.0, -1.0]
light_color = [1.0, 1.0, 1.0]
ambient = 0.2
"#;

    const MINIMAL: &str = r#"
[volume]
synthetic = "sphere"
[transfer]
points = [[0.0, 1, 1, 1, 0.0], [1.0, 1, 1, 1, 0.1]]
"#;

    fn parse(text: &str) -> Result<Scene> {
        Scene::parse(text, Path::new("/scenes"), Path::new("/scenes/test.toml"))
    }

    /// The message of a File error naming the test scene; anything else fails the test.
    fn error_message(text: &str) -> String {
        match parse(text) {
            Err(Error::File { path, message }) => {
                assert_eq!(path, Path::new("/scenes/test.toml"));
                assert!(!message.contains('\n'), "multi-line message: {message}");
                message
            }
            other => panic!("expected a File error for\n{text}\ngot {other:?}"),
        }
    }

    #[test]
    fn parses_the_spec_example() -> Result<()> {
        let scene = parse(SPEC_EXAMPLE)?;
        assert_eq!(
            scene.volume,
            VolumeSource::File(PathBuf::from("/scenes/head.nii.gz"))
        );
        assert_eq!(scene.window, Some([0.0, 255.0]));
        assert_eq!(scene.transfer.points().len(), 3);
        assert_eq!(scene.transfer.points()[1].rgba, [1.0, 0.8, 0.6, 0.05]);
        assert_eq!(scene.transfer.opacity_unit(), 1.0 / 256.0);
        assert_eq!(scene.classification, Classification::Post);
        assert_eq!(scene.camera.eye, DVec3::new(0.0, 0.0, 2.5));
        assert_eq!(
            scene.camera.projection,
            Projection::Perspective { fov_y: 30.0 }
        );
        assert_eq!((scene.camera.width, scene.camera.height), (256, 256));
        assert_eq!(scene.render.method, Method::Slice3d);
        assert_eq!(scene.render.compositing, Compositing::Under);
        assert_eq!(scene.render.sampling, Sampling::Step(1.0 / 256.0));
        assert_eq!(scene.render.framebuffer, FramebufferFormat::Rgba16F);
        // Without a light of its own, shading takes the [shadow] table's.
        assert_eq!(
            scene.shading,
            Some(Shading {
                light_dir: Some([-1.0; 3]),
                ..Shading::default()
            })
        );
        assert_eq!(
            scene.shadow,
            Some(Shadow {
                light_dir: [-1.0; 3],
                light_color: [1.0; 3],
                ambient: 0.2,
                light_resolution: None,
            })
        );
        assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
        assert_eq!(scene.base_dir, PathBuf::from("/scenes"));
        Ok(())
    }

    #[test]
    fn fills_defaults() -> Result<()> {
        let scene = parse(MINIMAL)?;
        assert_eq!(
            scene.volume,
            VolumeSource::Synthetic {
                kind: Synthetic::Sphere,
                size: [64; 3]
            }
        );
        assert_eq!(scene.window, None);
        assert_eq!(scene.transfer.opacity_unit(), DEFAULT_OPACITY_UNIT);
        assert_eq!(scene.classification, Classification::Post);
        let camera = scene.camera;
        assert_eq!(camera.eye, DVec3::new(0.0, 0.0, 2.5));
        assert_eq!(camera.target, DVec3::ZERO);
        assert_eq!(camera.up, DVec3::Y);
        assert_eq!(camera.projection, Projection::Perspective { fov_y: 30.0 });
        assert_eq!((camera.width, camera.height), (256, 256));
        assert_eq!(scene.render, RenderSettings::default());
        assert_eq!(scene.render.sampling, Sampling::Step(1.0 / 256.0));
        assert_eq!(scene.shading, None);
        assert_eq!(scene.shadow, None);
        assert!(scene.warnings.is_empty());
        Ok(())
    }

    #[test]
    fn orthographic_and_partial_tables() -> Result<()> {
        let text = format!(
            "{MINIMAL}\n[camera]\nprojection = \"orthographic\"\nwidth = 100\n\
             [render]\nslices = 300\ncompositing = \"mip\"\nframebuffer = \"rgba8\"\n\
             [shading]\nspecular = 0.5\n[shadow]\nlight_dir = [0, -1, 0]\n"
        );
        let scene = parse(&text)?;
        assert_eq!(
            scene.camera.projection,
            Projection::Orthographic { height: 1.2 }
        );
        assert_eq!((scene.camera.width, scene.camera.height), (100, 256));
        assert_eq!(scene.render.sampling, Sampling::Slices(300));
        assert_eq!(scene.render.compositing, Compositing::Mip);
        assert_eq!(scene.render.framebuffer, FramebufferFormat::Rgba8);
        assert_eq!(
            scene.shading,
            Some(Shading {
                specular: 0.5,
                light_dir: Some([0.0, -1.0, 0.0]),
                ..Shading::default()
            })
        );
        let shadow = scene.shadow.ok_or_else(|| Error::invalid("no shadow"))?;
        assert_eq!(shadow.light_color, [1.0; 3]);
        assert_eq!(shadow.ambient, 0.2);
        Ok(())
    }

    #[test]
    fn unknown_keys_become_warnings() -> Result<()> {
        let text = format!(
            "title = \"x\"\n{MINIMAL}\nfoo = 1\n[render]\nfoo = 2\nstep = 0.01\n[lighting]\nx = 1\n"
        );
        let scene = parse(&text)?;
        let expected = [
            "unknown key `title` (ignored)",
            "unknown key `transfer.foo` (ignored)",
            "unknown key `render.foo` (ignored)",
            "unknown key `lighting` (ignored)",
        ];
        for warning in expected {
            assert!(
                scene.warnings.iter().any(|w| w == warning),
                "{warning} not in {:?}",
                scene.warnings
            );
        }
        assert_eq!(scene.warnings.len(), expected.len(), "{:?}", scene.warnings);
        assert_eq!(scene.render.sampling, Sampling::Step(0.01));
        Ok(())
    }

    #[test]
    fn ignored_settings_warn() -> Result<()> {
        let text = format!("{MINIMAL}\n[camera]\northo_height = 2.0\n",);
        let scene = parse(&text)?;
        assert!(scene.warnings.iter().any(|w| w.contains("ortho_height")));
        let text = MINIMAL.replace(
            "synthetic = \"sphere\"",
            "synthetic = \"sphere\"\nwindow = [0, 9]",
        );
        let scene = parse(&text)?;
        assert_eq!(scene.window, None);
        assert!(scene.warnings.iter().any(|w| w.contains("volume.window")));
        Ok(())
    }

    #[test]
    fn relative_and_absolute_paths() -> Result<()> {
        let text = MINIMAL.replace("synthetic = \"sphere\"", "path = \"data/a.raw\"");
        let scene = parse(&text)?;
        assert_eq!(
            scene.volume,
            VolumeSource::File(PathBuf::from("/scenes/data/a.raw"))
        );
        let text = MINIMAL.replace("synthetic = \"sphere\"", "path = \"/abs/b.nrrd\"");
        assert_eq!(
            parse(&text)?.volume,
            VolumeSource::File(PathBuf::from("/abs/b.nrrd"))
        );
        Ok(())
    }

    #[test]
    fn overrides_replace_keys() -> Result<()> {
        let mut scene = parse(&format!("{MINIMAL}\n[render]\nslices = 100\n"))?;
        scene.apply(&Overrides {
            method: Some("raycast".into()),
            compositing: Some("xray".into()),
            step: Some(0.002),
            framebuffer: Some("rgba32f".into()),
            width: Some(640),
            height: Some(480),
            ..Overrides::default()
        })?;
        assert_eq!(scene.render.method, Method::Raycast);
        assert_eq!(scene.render.compositing, Compositing::XRay);
        assert_eq!(scene.render.sampling, Sampling::Step(0.002));
        assert_eq!(scene.render.framebuffer, FramebufferFormat::Rgba32F);
        assert_eq!((scene.camera.width, scene.camera.height), (640, 480));
        scene.apply(&Overrides {
            slices: Some(50),
            ..Overrides::default()
        })?;
        assert_eq!(scene.render.sampling, Sampling::Slices(50));
        // An empty override changes nothing.
        let before = scene.clone();
        scene.apply(&Overrides::default())?;
        assert_eq!(scene, before);
        Ok(())
    }

    #[test]
    fn bad_overrides_are_errors_and_change_nothing() -> Result<()> {
        let mut scene = parse(MINIMAL)?;
        let before = scene.clone();
        let bad = [
            Overrides {
                compositing: Some("add".into()),
                ..Overrides::default()
            },
            Overrides {
                step: Some(0.01),
                slices: Some(10),
                ..Overrides::default()
            },
            Overrides {
                step: Some(-1.0),
                ..Overrides::default()
            },
            Overrides {
                framebuffer: Some("rgb10".into()),
                width: Some(64),
                ..Overrides::default()
            },
            Overrides {
                width: Some(0),
                ..Overrides::default()
            },
            Overrides {
                height: Some(100_000),
                ..Overrides::default()
            },
            Overrides {
                method: Some("  ".into()),
                ..Overrides::default()
            },
        ];
        for o in &bad {
            assert!(
                matches!(scene.apply(o), Err(Error::Invalid(_))),
                "{o:?} accepted"
            );
            assert_eq!(scene, before);
        }
        Ok(())
    }

    #[test]
    fn malformed_scenes_are_errors() {
        let with = |table_line: &str| format!("{MINIMAL}\n{table_line}\n");
        let cases: Vec<(String, &str)> = vec![
            ("[volume\nsynthetic = 1".into(), "line 1"),
            ("this is not toml".into(), "line 1"),
            (String::new(), "missing [volume]"),
            (
                "[volume]\nsynthetic = \"sphere\"\npath = \"a.raw\"\n[transfer]\npoints = [[0,0,0,0,0]]".into(),
                "exactly one",
            ),
            ("[volume]\n[transfer]\npoints = [[0,0,0,0,0]]".into(), "volume needs"),
            (MINIMAL.replace("sphere", "torus"), "marschner-lobb"),
            ("[volume]\nsynthetic = \"sphere\"".into(), "transfer.points is required"),
            (
                MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[0.5, 1, 1, 1, 0.1], [0.2, 1, 1, 1, 0.1]"),
                "transfer.points[2]: x values must be sorted",
            ),
            (MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 1, 1, 0.1]"), "transfer.points[1] must have 5 numbers"),
            (MINIMAL.replace("0.1]", "1.5]"), "transfer.points[1]: x and a must lie in [0, 1]"),
            (MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.5, 1, 1, 1, 0.1]"), "transfer.points[1]: x and a must lie in [0, 1]"),
            (MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 1, -0.5, 1, 0.1]"), "r, g and b must not be negative"),
            (MINIMAL.replace("0.1]", "nan]"), "non-finite"),
            (MINIMAL.replace("points = [[", "points = []\n#"), "at least one"),
            (with("opacity_unit = 0"), "transfer.opacity_unit"),
            (with("classification = \"late\""), "preintegrated"),
            (with("[camera]\nwidth = 0"), "camera.width must be between 1 and 16384"),
            (with("[camera]\nheight = 20000"), "camera.height must be between 1 and 16384"),
            (with("[camera]\nwidth = \"wide\""), "line"),
            (with("[camera]\neye = [0, 0]"), "camera.eye must be three numbers"),
            (with("[camera]\neye = [0, inf, 0]"), "camera.eye"),
            (with("[camera]\neye = [0, 0, 0]"), "coincide"),
            (with("[camera]\nup = [0, 0, 1]"), "parallel"),
            (with("[camera]\nfov_y = 180"), "camera.fov_y"),
            (with("[camera]\nprojection = \"fisheye\""), "orthographic"),
            (with("[camera]\nprojection = \"orthographic\"\northo_height = -1"), "ortho_height"),
            (with("[render]\nstep = 0.01\nslices = 3"), "alternatives"),
            (with("[render]\nstep = -0.01"), "render.step"),
            (with("[render]\nstep = nan"), "render.step"),
            (with("[render]\nslices = 0"), "render.slices"),
            (with("[render]\ncompositing = \"add\""), "render.compositing"),
            (with("[render]\nframebuffer = \"rgb565\""), "rgba16f"),
            (with("[render]\nbackground = [0, 0, 0, 1]"), "render.background"),
            (with("[render]\nmethod = \"\""), "render.method"),
            (with("[shading]\nambient = -1"), "shading.ambient"),
            (with("[shadow]\nambient = 0.5"), "shadow.light_dir is required"),
            (with("[[opaque]]\ncolor = [1, 1, 1]"), "opaque[0].corners is required"),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0]]\ncolor = [1, 1, 1]"),
                "opaque[0].corners must be four",
            ),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0]]\ncolor = [1, 1, 1]"),
                "opaque[0]: the corners are not planar",
            ),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]\ncolor = [1, 1, 1]"),
                "opaque[0]: the quad is not convex",
            ),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]"),
                "opaque[0].color is required",
            ),
            (with("[shadow]\nlight_dir = [0, 0, 0]"), "zero vector"),
            (MINIMAL.replace("\"sphere\"", "\"sphere\"\nsize = [64, 0, 64]"), "volume.size[1]"),
            (MINIMAL.replace("\"sphere\"", "\"sphere\"\nsize = [4096, 4096, 4096]"), "voxels"),
            (MINIMAL.replace("\"sphere\"", "\"sphere\"\nsize = [64, 64]"), "volume.size"),
            (
                MINIMAL.replace("synthetic = \"sphere\"", "path = \"a.raw\"\nsize = [8, 8, 8]"),
                "only applies",
            ),
            (
                MINIMAL.replace("synthetic = \"sphere\"", "path = \"a.raw\"\nwindow = [1, nan]"),
                "volume.window",
            ),
            ("volume = 3".into(), "line 1"),
        ];
        for (text, needle) in &cases {
            let message = error_message(text);
            assert!(
                message.contains(needle),
                "message `{message}` lacks `{needle}` for\n{text}"
            );
        }
    }

    #[test]
    fn conventions_of_spec_sections_1_2_and_5() -> Result<()> {
        // An explicit window with lo = hi is a threshold, not an error.
        let file = MINIMAL.replace(
            "synthetic = \"sphere\"",
            "path = \"a.raw\"\nwindow = [7, 7]",
        );
        assert_eq!(parse(&file)?.window, Some([7.0, 7.0]));
        // Colours may exceed 1 (HDR emission).
        let hdr = parse(&MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 4, 2.5, 1, 0.1]"))?;
        assert_eq!(hdr.transfer.evaluate(1.0), [4.0, 2.5, 1.0, 0.1]);
        // shading.light_dir points from the light into the scene: the light lies at -light_dir.
        let lit = parse(&format!("{MINIMAL}[shading]\nlight_dir = [0, 0, -2]\n"))?;
        let model = ShadingModel::from(lit.shading.as_ref().expect("shading"));
        assert_eq!(model.towards_light, Some(DVec3::Z));
        // With a [shadow] table its light is the light: inherited when absent, ...
        let shadow = "[shadow]\nlight_dir = [0, -1, 0]\n";
        let inherited = parse(&format!("{MINIMAL}[shading]\nambient = 0.1\n{shadow}"))?;
        let model = ShadingModel::from(inherited.shading.as_ref().expect("shading"));
        assert_eq!(model.towards_light, Some(DVec3::Y));
        // ... the same after normalising is fine, a different one is an error.
        parse(&format!(
            "{MINIMAL}[shading]\nlight_dir = [0, -3, 0]\n{shadow}"
        ))?;
        let message = error_message(&format!(
            "{MINIMAL}[shading]\nlight_dir = [0, 1, 0]\n{shadow}"
        ));
        assert!(
            message.contains("differs from shadow.light_dir"),
            "{message}"
        );
        Ok(())
    }

    #[test]
    fn toml_errors_carry_line_and_column() {
        let message =
            error_message("[volume]\nsynthetic = \"sphere\"\n[camera]\nwidth = \"wide\"\n");
        assert!(message.starts_with("line 4, column 9:"), "{message}");
    }

    #[test]
    fn load_reports_missing_file_and_resolves_against_its_directory() -> Result<()> {
        let missing = Path::new("/nonexistent-dvr-dir/scene.toml");
        match Scene::load(missing) {
            Err(Error::File { path, message }) => {
                assert_eq!(path, missing);
                assert!(message.contains("cannot read"), "{message}");
            }
            other => panic!("expected a File error, got {other:?}"),
        }
        let dir = std::env::temp_dir().join(format!("dvr-scene-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| Error::invalid(e.to_string()))?;
        let file = dir.join("s.toml");
        let text = MINIMAL.replace("synthetic = \"sphere\"", "path = \"v.raw\"");
        std::fs::write(&file, text).map_err(|e| Error::invalid(e.to_string()))?;
        let scene = Scene::load(&file);
        let _ = std::fs::remove_dir_all(&dir);
        let scene = scene?;
        assert_eq!(scene.volume, VolumeSource::File(dir.join("v.raw")));
        assert_eq!(scene.base_dir, dir);
        Ok(())
    }

    #[test]
    fn demo_scene_is_valid() -> Result<()> {
        let scene = Scene::demo()?;
        assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
        assert_eq!(
            scene.volume,
            VolumeSource::Synthetic {
                kind: Synthetic::MarschnerLobb,
                size: [64; 3]
            }
        );
        assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
        assert_eq!(scene.render.method, Method::Slice3d);
        assert_eq!(scene.render.compositing, Compositing::Under);
        assert_eq!(scene.render.sampling, Sampling::Step(1.0 / 256.0));
        assert!(!scene.camera.is_orthographic());
        Ok(())
    }

    #[test]
    fn enum_names_round_trip() {
        for c in Classification::ALL {
            assert_eq!(c.name().parse::<Classification>().ok(), Some(c));
        }
        for f in FramebufferFormat::ALL {
            assert_eq!(f.name().parse::<FramebufferFormat>().ok(), Some(f));
        }
    }
}

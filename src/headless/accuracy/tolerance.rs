//! `render.tolerance` (docs/MODEL.md §8, "The accuracy budget"): given the largest error
//! a user accepts on every channel of 99.9 % of the pixels, the fastest settings that keep it,
//! among those the scene leaves open (a key given beside the tolerance stays as given).
//!
//! The tolerance `T` is shared out, each share bounding one approximation:
//! - sampling and the device's filtering and table, `T / 2`: the step is calibrated on a small
//!   image of the scene (at most [`CALIBRATION_SIDE`] pixels on a side): starting at two
//!   voxels and halving down to 1/16 voxel, the coarsest step whose render (rgba32f, no early
//!   termination) is within the share of the CPU reference (at a quarter of that step) on
//!   99.9 % of its pixels. The
//!   reference, not the halving estimate `|R(h) - R(h/2)|` of two renders: the device's
//!   filtering error (trilinear weights of 8 bits on lavapipe) does not shrink with the step,
//!   so on the Colin27 head the renders' differences only halve as the step does, and halving
//!   would never agree; against the reference the render's whole error is measured;
//! - early termination (ray casters, emission-absorption and x-ray), `T / 8`: a ray stops at
//!   opacity `1 - (T / 8) / M`, `M` the brightest colour behind (`scene::brightest`), which
//!   drops at most `T / 8`;
//! - framebuffer rounding, `T / 8`: the narrowest format whose rounding over the pixel's
//!   blends fits, `n` blends rounding by at most `min(n, 3 sqrt n)` half units in the last
//!   place (`n` = 1 for a ray caster's one write, the slice count for a slicer);
//! - the rest, `T / 4`, a margin for the pixels of the full image that the calibration image
//!   does not sample.
//!
//! Empty-space skipping is exact (but for docs/MODEL.md's Known difference 8) and always on. The calibration depends only on the scene
//! (never on the keys chosen here), so its result is cached by the scene's contents, the
//! device and this version: a cache changes how fast a choice is found, never the choice.

use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{dropped_by_termination, rounding_per_blend, PASSING_FRACTION};
use crate::error::{Error, Result};
use crate::headless::render_scene;
use crate::model::{Method, Sampling};
use crate::output::FloatImage;
use crate::scene::{brightest, early_termination_within, FramebufferFormat, Scene, MIN_STEP};
use crate::volume::Volume;
use crate::vulkan::Context;

/// The share of the tolerance the sampling distance may take.
pub const SAMPLING_SHARE: f64 = 0.5;
/// The share early termination may take.
pub const TERMINATION_SHARE: f64 = 0.125;
/// The share framebuffer rounding may take.
pub const FRAMEBUFFER_SHARE: f64 = 0.125;
/// The calibration image's longest side, in pixels.
pub const CALIBRATION_SIDE: u32 = 128;
/// Steps tried, as powers of two of the smallest voxel spacing: 2 voxels down to 1/16.
const COARSEST_STEP: i32 = 1;
const FINEST_STEP: i32 = -4;

/// The sampling distance a tolerance chose.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ChosenStep {
    /// In box units.
    pub step: f64,
    /// In voxels (of the smallest spacing).
    pub voxels: f64,
    /// The calibration render's error against the reference, on 99.9 % of its pixels.
    pub sampling_error: f64,
    /// The calibration image's size.
    pub calibration_size: [u32; 2],
    /// Whether the calibration came from the cache.
    pub cached: bool,
    /// Why the calibration could not be cached, where it could not (the next render
    /// calibrates again).
    pub cache_warning: Option<String>,
}

/// What a tolerance chose, and what it is estimated to keep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ToleranceChoice {
    pub tolerance: f64,
    /// `None`: the scene gives the step (or slices), or the method is the reference.
    pub step: Option<ChosenStep>,
    /// `None`: given, or the method does not terminate rays.
    pub early_termination: Option<f64>,
    /// `None`: given, or the method does not skip.
    pub empty_space_skipping: Option<bool>,
    /// `None`: given, or the method is the reference. The format's name.
    pub framebuffer: Option<&'static str>,
    /// The estimated error of the chosen settings by term (sampling is the calibration's
    /// estimate; the others are bounds), and their sum.
    pub terms: Vec<(&'static str, f64)>,
    pub estimated_error: f64,
    /// Whether the settings keep the tolerance: false when even the finest step tried does
    /// not (the render then uses it, the best there is).
    pub reached: bool,
}

impl ToleranceChoice {
    /// One line for stderr: what was chosen and the error it is estimated to keep.
    pub fn summary(&self) -> String {
        let mut parts = Vec::new();
        if let Some(step) = &self.step {
            parts.push(format!(
                "step {:.6} ({} voxel; calibrated at {}x{}{}: sampling error {:.2e} on 99.9 % of pixels)",
                step.step,
                step.voxels,
                step.calibration_size[0],
                step.calibration_size[1],
                if step.cached { ", cached" } else { "" },
                step.sampling_error
            ));
        }
        if let Some(threshold) = self.early_termination {
            parts.push(format!("early termination {threshold:.6}"));
        }
        if let Some(on) = self.empty_space_skipping {
            parts.push(format!("skipping {}", if on { "on" } else { "off" }));
        }
        if let Some(format) = self.framebuffer {
            parts.push(format!("framebuffer {format}"));
        }
        if parts.is_empty() {
            parts.push(
                "nothing to choose (every speed key is given, or the method is exact)".to_owned(),
            );
        }
        format!(
            "tolerance {}: {}; estimated error {:.2e}{}",
            self.tolerance,
            parts.join(", "),
            self.estimated_error,
            if self.reached {
                ""
            } else {
                " (NOT within the tolerance)"
            }
        )
    }
}

/// Sets the speed settings of `scene` that it leaves open to the fastest within its
/// `render.tolerance`, calibrating the step on `ctx` (through `cache`, a directory, when
/// given). `None` when the scene has no tolerance. The reference is exact and chooses nothing.
pub fn apply_tolerance(
    ctx: Option<&Context>,
    scene: &mut Scene,
    volume: &Volume,
    cache: Option<&Path>,
) -> Result<Option<ToleranceChoice>> {
    let Some(tolerance) = scene.render.tolerance else {
        return Ok(None);
    };
    let mut choice = ToleranceChoice {
        tolerance,
        step: None,
        early_termination: None,
        empty_space_skipping: None,
        framebuffer: None,
        terms: Vec::new(),
        estimated_error: 0.0,
        reached: true,
    };
    if !scene.render.method.row().runs_on_gpu() {
        return Ok(Some(choice));
    }
    // What renders: a ray caster or slice2d with `[shadow]` renders half-angle slicing.
    let (method, _) = crate::headless::scene_renderer::resolve_method(
        scene.render.method,
        scene.shadow.is_some(),
        scene.render.compositing,
    )?;
    let ctx = ctx.ok_or_else(|| Error::invalid(format!("method {method} needs a GPU context")))?;
    let given = |key: &str| scene.render.given.contains(&key);
    let half = volume.half_extent();
    if !given("step") {
        let step = calibrated_step(ctx, scene, volume, tolerance * SAMPLING_SHARE, cache)?;
        scene.render.sampling = Sampling::Step(step.step);
        choice.reached = step.sampling_error <= tolerance * SAMPLING_SHARE;
        choice.terms.push(("sampling", step.sampling_error));
        choice.step = Some(step);
    }
    let light = brightest(&scene.transfer, scene.render.background, &scene.opaque);
    let row = method.row();
    let terminates = row.terminates(scene.render.compositing);
    if terminates && !given("early_termination") {
        let threshold =
            early_termination_within(tolerance * TERMINATION_SHARE, light).clamp(0.5, 1.0);
        scene.render.early_termination = threshold;
        choice.early_termination = Some(threshold);
    }
    if terminates {
        let threshold = scene.render.early_termination;
        let dropped = dropped_by_termination(row, scene.render.compositing, threshold, light);
        choice.terms.push(("early termination", dropped));
    }
    if row.supports.empty_space_skipping && !given("empty_space_skipping") {
        scene.render.empty_space_skipping = true;
        choice.empty_space_skipping = Some(true);
    }
    // A slicer blends once per slice: about as many as the box's diagonal holds steps.
    let blends = if row.slices() {
        (2.0 * half.length() / scene.render.sampling.step(half)).ceil() + 1.0
    } else {
        1.0
    };
    let rounding = |format: FramebufferFormat| {
        rounding_per_blend(format, light) * blends.min(3.0 * blends.sqrt())
    };
    if !given("framebuffer") {
        // rgba8 clamps: only where nothing brighter than 1 can reach the pixel.
        let format = [
            FramebufferFormat::Rgba8,
            FramebufferFormat::Rgba16F,
            FramebufferFormat::Rgba32F,
        ]
        .into_iter()
        .filter(|&f| f != FramebufferFormat::Rgba8 || light <= 1.0)
        .find(|&f| rounding(f) <= tolerance * FRAMEBUFFER_SHARE)
        .unwrap_or(FramebufferFormat::Rgba32F);
        scene.render.framebuffer = format;
        choice.framebuffer = Some(format.name());
    }
    choice
        .terms
        .push(("framebuffer rounding", rounding(scene.render.framebuffer)));
    choice.estimated_error = choice.terms.iter().map(|(_, e)| e).sum();
    // A key given beside the tolerance may spend more than its share.
    choice.reached = choice.reached && choice.estimated_error <= tolerance;
    Ok(Some(choice))
}

/// What the cache holds for one scene: the chosen power of two and its estimate, under the
/// full key (so that a hash collision is a miss, not a wrong step).
#[derive(Serialize, Deserialize)]
struct CachedCalibration {
    key: String,
    exponent: i32,
    sampling_error: f64,
}

/// Changed whenever what a calibration measures changes (the renderers, the table, the
/// search), so that older cache entries become misses.
const CALIBRATION_VERSION: u32 = 1;

/// The calibration's key: everything the calibration renders depend on: the scene's keys
/// but the chosen ones, the volume as loaded (dims, extent, value range) and every file it
/// was read from (size and modification time), the device and this version.
fn calibration_key(
    ctx: &Context,
    scene: &Scene,
    volume: &Volume,
    share: f64,
    size: [u32; 2],
) -> String {
    let files: Vec<String> = scene
        .probe_volume()
        .map(|probe| probe.files)
        .unwrap_or_default()
        .iter()
        .map(|path| {
            let meta = std::fs::metadata(path).ok();
            format!(
                "{} ({:?} bytes, modified {:?})",
                path.display(),
                meta.as_ref().map(std::fs::Metadata::len),
                meta.and_then(|m| m.modified().ok())
            )
        })
        .collect();
    let r = &scene.render;
    format!(
        "dvr {} calibration {CALIBRATION_VERSION} on {} | {:?} {files:?} {:?} {:?} {:?} {:?} | {:?} {:?} {:?} | {:?} | {} {} {:?} {} {} {} {} | {:?} {:?} {:?} | share {share} at {size:?}",
        env!("CARGO_PKG_VERSION"),
        ctx.device_name(),
        scene.volume,
        volume.dims(),
        volume.half_extent(),
        volume.value_range(),
        scene.window,
        scene.transfer,
        scene.classification,
        scene.classified_format,
        scene.camera,
        r.method,
        r.compositing.name(),
        r.background,
        r.jitter,
        r.jitter_seed,
        r.slice2d_correction,
        r.empty_space_skipping,
        scene.shading,
        scene.shadow,
        scene.opaque,
    )
}

/// Writes a cache entry whole or not at all (never through a link), making its directory.
fn write_cache_entry(file: &Path, text: String) -> Result<()> {
    if let Some(dir) = file.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::file(dir, e.to_string()))?;
    }
    crate::output::file::write_file(
        file,
        crate::output::file::FileFormat::Toml,
        text.into_bytes(),
    )
}

fn cache_file(dir: &Path, key: &str) -> PathBuf {
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    key.hash(&mut hasher);
    dir.join(format!("tolerance-{:016x}.toml", hasher.finish()))
}

/// The calibration image's size: the scene's, scaled so its longest side is at most
/// [`CALIBRATION_SIDE`].
fn calibration_size(width: u32, height: u32) -> [u32; 2] {
    let scale = (f64::from(CALIBRATION_SIDE) / f64::from(width.max(height))).min(1.0);
    [width, height].map(|n| ((f64::from(n) * scale).round() as u32).max(1))
}

/// The 99.9th percentile over pixels of the largest channel difference between two images.
fn passing_difference(a: &FloatImage, b: &FloatImage) -> f64 {
    let mut worst: Vec<f64> = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            (0..4)
                .map(|c| f64::from((p[c] - q[c]).abs()))
                .map(|d| if d.is_nan() { f64::INFINITY } else { d })
                .fold(0.0, f64::max)
        })
        .collect();
    worst.sort_by(f64::total_cmp);
    let index = ((worst.len() as f64 * PASSING_FRACTION).ceil() as usize).saturating_sub(1);
    worst.get(index).copied().unwrap_or(0.0)
}

/// The coarsest step whose render is within `share` of the reference (module docs), or the
/// most accurate tried when none is.
fn calibrated_step(
    ctx: &Context,
    scene: &Scene,
    volume: &Volume,
    share: f64,
    cache: Option<&Path>,
) -> Result<ChosenStep> {
    let half = volume.half_extent();
    let dims = volume.dims();
    let voxel = (0..3)
        .map(|a| 2.0 * half[a] / f64::from(dims[a]))
        .fold(f64::INFINITY, f64::min);
    let size = calibration_size(scene.camera.width, scene.camera.height);
    let key = calibration_key(ctx, scene, volume, share, size);
    let chosen = |exponent: i32, sampling_error: f64, cached: bool| ChosenStep {
        step: voxel * 2f64.powi(exponent),
        voxels: 2f64.powi(exponent),
        sampling_error,
        calibration_size: size,
        cached,
        cache_warning: None,
    };
    let file = cache.map(|dir| cache_file(dir, &key));
    if let Some(file) = &file {
        let hit = crate::input::open_regular(file)
            .ok()
            .and_then(|(file, _)| {
                let mut text = String::new();
                std::io::Read::read_to_string(&mut std::io::Read::take(file, 1 << 16), &mut text)
                    .ok()
                    .map(|_| text)
            })
            .and_then(|text| toml::from_str::<CachedCalibration>(&text).ok())
            .filter(|c| c.key == key && (FINEST_STEP..=COARSEST_STEP).contains(&c.exponent));
        if let Some(hit) = hit {
            return Ok(chosen(hit.exponent, hit.sampling_error, true));
        }
    }
    // The calibration renders measure sampling alone: no termination, a float framebuffer.
    let mut small = scene.clone();
    small.camera.width = size[0];
    small.camera.height = size[1];
    small.render.early_termination = 1.0;
    small.render.framebuffer = FramebufferFormat::Rgba32F;
    small.render.tolerance = None;
    // From the coarsest step to the finest: the first within the share, else the best. Steps
    // below MIN_STEP (strongly anisotropic voxels) are not tried; where even the coarsest
    // is, MIN_STEP is.
    let tried: Vec<i32> = (FINEST_STEP..=COARSEST_STEP)
        .rev()
        .filter(|&e| voxel * 2f64.powi(e) >= MIN_STEP)
        .collect();
    if tried.is_empty() {
        return Ok(ChosenStep {
            step: MIN_STEP,
            voxels: MIN_STEP / voxel,
            sampling_error: f64::INFINITY,
            calibration_size: size,
            cached: false,
            cache_warning: None,
        });
    }
    let mut best = (tried[0], f64::INFINITY);
    for exponent in tried {
        let step = voxel * 2f64.powi(exponent);
        // The reference at a quarter of the step (and at most a quarter voxel) is within
        // about a sixteenth of the render's own sampling error of the integral.
        small.render.sampling = Sampling::Step(step);
        let mut reference = small.clone();
        reference.render.method = Method::Reference;
        reference.render.sampling = Sampling::Step((0.25 * step).max(MIN_STEP));
        let reference = render_scene(None, &reference, volume)?.image;
        let rendered = render_scene(Some(ctx), &small, volume)?.image;
        let error = passing_difference(&rendered, &reference);
        // Every step tried before was over the share, so one within it is also the best.
        if error <= best.1 {
            best = (exponent, error);
        }
        if error <= share {
            break;
        }
    }
    let mut step = chosen(best.0, best.1, false);
    if let Some(file) = &file {
        // A cache that cannot be written only costs the next render a calibration; the
        // caller warns.
        let entry = CachedCalibration {
            key,
            exponent: best.0,
            sampling_error: best.1,
        };
        let written = toml::to_string(&entry)
            .map_err(|e| e.to_string())
            .and_then(|text| write_cache_entry(file, text).map_err(|e| e.to_string()));
        step.cache_warning = written.err().map(|why| {
            format!(
                "the calibration cache {} cannot be written ({why}); each render calibrates again (DVR_CACHE_DIR sets another directory)",
                file.parent().unwrap_or(file).display()
            )
        });
    }
    Ok(step)
}

impl ToleranceChoice {
    /// What a caller should warn of (one line each, without a prefix): a calibration that
    /// could not be cached, and a tolerance the settings are not estimated to reach.
    pub fn warnings(&self) -> Vec<String> {
        let cache = self.step.as_ref().and_then(|s| s.cache_warning.clone());
        let unreached = (!self.reached).then(|| {
            format!(
                "render.tolerance {} is not reached: the settings are estimated to keep {:.2e} (the finest step tried, or keys given beside it, spend more)",
                self.tolerance, self.estimated_error
            )
        });
        cache.into_iter().chain(unreached).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_calibration_image_keeps_the_aspect_within_its_side() {
        assert_eq!(calibration_size(512, 256), [128, 64]);
        assert_eq!(calibration_size(64, 48), [64, 48]);
        assert_eq!(calibration_size(16384, 1), [128, 1]);
    }

    #[test]
    fn the_passing_difference_leaves_out_the_worst_tenth_of_a_percent() {
        let n = 2000;
        let a = FloatImage::filled(n, 1, [0.0; 4]);
        let mut b = a.clone();
        // Two pixels of 2000 (0.1 %) far off, the rest 1e-3 off in one channel.
        for (i, p) in b.pixels.iter_mut().enumerate() {
            p[1] = if i < 2 { 0.5 } else { 1e-3 };
        }
        assert!((passing_difference(&a, &b) - 1e-3).abs() < 1e-9);
        b.pixels[2][3] = f32::NAN;
        assert_eq!(passing_difference(&a, &b), 0.5);
    }
}

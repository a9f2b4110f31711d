//! Headless image tests, for users as for our own suite: load the PNG or EXR a render wrote,
//! compare two images the way the Vulkan CTS's `tcuImageCompare` does (a threshold per
//! channel, a bounded count or fraction of pixels over it, RMSE, max and PSNR reported), and on
//! failure write the actual, expected and difference images beside each other.
//!
//! ```no_run
//! use dvr::testing::{check_images, load_image, CompareBounds};
//! # fn main() -> dvr::Result<()> {
//! let actual = load_image("out.exr".as_ref())?.image;
//! let expected = load_image("golden.exr".as_ref())?.image;
//! let bounds = CompareBounds::uniform(2e-3).with_rmse(5e-4).with_failing_fraction(1e-3);
//! check_images("my-tf", &actual, &expected, &bounds, "target/image-failures".as_ref())?;
//! # Ok(())
//! # }
//! ```

use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::output::{FloatImage, PngAlpha};

/// An image read from a file: its pixels as fractions of 1 (8-bit values over 255, 16-bit
/// over 65535, float as stored), and whether the file has an alpha channel (1 where not).
#[derive(Clone, Debug, PartialEq)]
pub struct LoadedImage {
    pub image: FloatImage,
    pub has_alpha: bool,
}

/// Reads a PNG (8 or 16 bits, grey or colour, with or without alpha), an OpenEXR file, or a
/// portable float map (`.pfm`, grey `Pf` or colour `PF`: how a peer's float readback, such as
/// `benches/vtk_compare.py`'s, reaches `dvr compare`).
pub fn load_image(path: &Path) -> Result<LoadedImage> {
    let (file, _) = crate::input::open_regular(path)
        .map_err(|why| Error::file(path, format!("cannot open the image: {why}")))?;
    let mut reader = std::io::BufReader::new(file);
    if path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("pfm"))
    {
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut reader, &mut bytes)
            .map_err(|e| Error::file(path, format!("cannot read the image: {e}")))?;
        return decode_pfm(&bytes).map_err(|why| Error::file(path, format!("not a PFM: {why}")));
    }
    let mut decoder = image::ImageReader::new(reader);
    if let Ok(format) = image::ImageFormat::from_path(path) {
        decoder.set_format(format);
    }
    let decoded = decoder
        .with_guessed_format()
        .map_err(|e| Error::file(path, format!("cannot read the image: {e}")))?
        .decode()
        .map_err(|e| Error::file(path, format!("cannot decode the image: {e}")))?;
    let has_alpha = decoded.color().has_alpha();
    let rgba = decoded.to_rgba32f();
    let (width, height) = rgba.dimensions();
    let pixels = rgba.pixels().map(|p| p.0).collect();
    Ok(LoadedImage {
        image: FloatImage {
            width,
            height,
            pixels,
        },
        has_alpha,
    })
}

/// A portable float map: `PF` (RGB) or `Pf` (grey), width and height, a scale whose sign is
/// the byte order (negative: little-endian), then rows of f32 from the bottom row up.
fn decode_pfm(bytes: &[u8]) -> std::result::Result<LoadedImage, String> {
    // The header is three whitespace-separated tokens after the magic, then one whitespace byte.
    let mut fields = Vec::new();
    let mut at = 0;
    while fields.len() < 4 {
        while bytes.get(at).is_some_and(u8::is_ascii_whitespace) {
            at += 1;
        }
        let start = at;
        while bytes.get(at).is_some_and(|b| !b.is_ascii_whitespace()) {
            at += 1;
        }
        if start == at {
            return Err("the header ends early".into());
        }
        fields.push(String::from_utf8_lossy(&bytes[start..at]).into_owned());
    }
    let channels = match fields[0].as_str() {
        "PF" => 3,
        "Pf" => 1,
        other => return Err(format!("magic `{other}` is neither PF nor Pf")),
    };
    let size = |text: &str| match text.parse::<u32>() {
        Ok(n) if (1..=crate::scene::MAX_IMAGE_SIDE).contains(&n) => Ok(n),
        _ => Err(format!(
            "size `{text}` is not in [1, {}]",
            crate::scene::MAX_IMAGE_SIDE
        )),
    };
    let (width, height) = (size(&fields[1])?, size(&fields[2])?);
    let scale: f64 = fields[3]
        .parse()
        .map_err(|_| format!("scale `{}` is not a number", fields[3]))?;
    let data = bytes.get(at + 1..).unwrap_or(&[]);
    let values = width as usize * height as usize * channels;
    if data.len() != values * 4 {
        return Err(format!(
            "{width}x{height}x{channels} needs {} bytes of samples, the file has {}",
            values * 4,
            data.len()
        ));
    }
    let sample = |i: usize| {
        let b: [u8; 4] = data[4 * i..4 * i + 4].try_into().expect("4 bytes");
        if scale < 0.0 {
            f32::from_le_bytes(b)
        } else {
            f32::from_be_bytes(b)
        }
    };
    let mut pixels = Vec::with_capacity(width as usize * height as usize);
    for row in (0..height as usize).rev() {
        for column in 0..width as usize {
            let first = (row * width as usize + column) * channels;
            let rgb = if channels == 3 {
                [sample(first), sample(first + 1), sample(first + 2)]
            } else {
                [sample(first); 3]
            };
            pixels.push([rgb[0], rgb[1], rgb[2], 1.0]);
        }
    }
    Ok(LoadedImage {
        image: FloatImage {
            width,
            height,
            pixels,
        },
        has_alpha: false,
    })
}

/// How many pixels may exceed the per-channel threshold.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FailBudget {
    /// At most this many pixels.
    Count(usize),
    /// At most this fraction of the pixels (rounded down).
    Fraction(f64),
}

impl FailBudget {
    /// The number of failing pixels allowed among `pixels`.
    pub fn allowed(self, pixels: usize) -> usize {
        match self {
            Self::Count(n) => n,
            // A hair over, so that 0.29 of 100 allows 29 rather than 28.999999999999996.
            Self::Fraction(f) => {
                (f.clamp(0.0, 1.0) * pixels as f64 * (1.0 + 1e-12)).floor() as usize
            }
        }
    }
}

/// The bounds of a comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CompareBounds {
    /// The largest absolute difference per channel (r, g, b, a) with which a pixel passes.
    pub threshold: [f64; 4],
    /// How many pixels may fail (exceed the threshold on some channel).
    pub failing: FailBudget,
    /// The largest RMSE over the passing pixels; `None`: not bounded.
    pub rmse: Option<f64>,
    /// Compare alpha as well as RGB.
    pub alpha: bool,
}

impl CompareBounds {
    /// `threshold` on every channel, alpha included, no failing pixel, RMSE not bounded.
    pub fn uniform(threshold: f64) -> Self {
        Self {
            threshold: [threshold; 4],
            failing: FailBudget::Count(0),
            rmse: None,
            alpha: true,
        }
    }

    pub fn with_rmse(self, rmse: f64) -> Self {
        Self {
            rmse: Some(rmse),
            ..self
        }
    }

    pub fn with_failing_pixels(self, count: usize) -> Self {
        Self {
            failing: FailBudget::Count(count),
            ..self
        }
    }

    pub fn with_failing_fraction(self, fraction: f64) -> Self {
        Self {
            failing: FailBudget::Fraction(fraction),
            ..self
        }
    }

    /// RGB only.
    pub fn without_alpha(self) -> Self {
        Self {
            alpha: false,
            ..self
        }
    }
}

/// What a comparison measured, over the compared channels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    pub max_abs: f64,
    /// Over every pixel.
    pub rmse: f64,
    /// Over the pixels within the threshold (what the failing budget leaves out).
    pub rmse_passing: f64,
    /// Peak signal-to-noise ratio with peak 1, in dB (infinite for identical images).
    pub psnr: f64,
    /// Pixels over the threshold on some channel.
    pub failing: usize,
    pub pixels: usize,
}

impl Comparison {
    /// Whether this meets `bounds`.
    pub fn within(&self, bounds: &CompareBounds) -> bool {
        self.failing <= bounds.failing.allowed(self.pixels)
            && bounds.rmse.map_or(true, |limit| self.rmse_passing <= limit)
    }

    /// `rmse=R max_abs=M psnr=P failing=K/N`, the line `dvr compare` prints.
    pub fn summary(&self) -> String {
        let psnr = if self.psnr.is_finite() {
            format!("{:.2}", self.psnr)
        } else if self.psnr > 0.0 {
            "inf".to_owned() // identical
        } else {
            "-inf".to_owned() // NaN or infinite differences
        };
        format!(
            "rmse={:.6e} max_abs={:.6e} psnr={psnr} failing={}/{}",
            self.rmse, self.max_abs, self.failing, self.pixels
        )
    }
}

/// Compares `actual` with `expected` (the same size) under `bounds`.
pub fn compare(
    actual: &FloatImage,
    expected: &FloatImage,
    bounds: &CompareBounds,
) -> Result<Comparison> {
    compare_within(actual, expected, bounds, None)
}

/// [`compare`] with a per-pixel `allowance` (RGBA, the images' size) added to the threshold:
/// a pixel fails where a channel differs by more than `threshold + allowance` (an
/// [`ErrorBudget`]'s varying terms, for example).
pub fn compare_within(
    actual: &FloatImage,
    expected: &FloatImage,
    bounds: &CompareBounds,
    allowance: Option<&FloatImage>,
) -> Result<Comparison> {
    let sizes_differ = |a: &FloatImage, b: &FloatImage| {
        (a.width, a.height) != (b.width, b.height) || a.pixels.len() != b.pixels.len()
    };
    if allowance.is_some_and(|a| sizes_differ(a, expected)) {
        return Err(Error::invalid(
            "the allowance differs in size from the images",
        ));
    }
    if sizes_differ(actual, expected) {
        return Err(Error::invalid(format!(
            "the images differ in size: {}x{} and {}x{}",
            actual.width, actual.height, expected.width, expected.height
        )));
    }
    let channels = if bounds.alpha { 4 } else { 3 };
    let (mut sum, mut passing_sum, mut max_abs) = (0.0f64, 0.0f64, 0.0f64);
    let mut failing = 0;
    for (index, (a, e)) in actual.pixels.iter().zip(&expected.pixels).enumerate() {
        let mut pixel = 0.0;
        let mut fails = false;
        for c in 0..channels {
            let d = if a[c] == e[c] {
                0.0 // equal infinities too
            } else {
                (f64::from(a[c]) - f64::from(e[c])).abs()
            };
            // NaN against anything is as far off as can be.
            let d = if d.is_nan() { f64::INFINITY } else { d };
            max_abs = max_abs.max(d);
            pixel += d * d;
            let extra = allowance
                .map_or(0.0, |image| f64::from(image.pixels[index][c]))
                .max(0.0); // a NaN allowance allows nothing
            fails |= d > bounds.threshold[c] + extra;
        }
        sum += pixel;
        if fails {
            failing += 1;
        } else {
            passing_sum += pixel;
        }
    }
    let pixels = actual.pixels.len();
    let mean = |total: f64, count: usize| total / (count.max(1) * channels) as f64;
    let mse = mean(sum, pixels);
    Ok(Comparison {
        max_abs,
        rmse: mse.sqrt(),
        rmse_passing: mean(passing_sum, pixels - failing).sqrt(),
        psnr: if mse.is_nan() {
            f64::NEG_INFINITY
        } else {
            -10.0 * mse.log10()
        },
        failing,
        pixels,
    })
}

/// `|actual - expected|` per channel times `scale` (so that 1 is where `1 / scale` is), alpha 1;
/// NaN differences are infinite (white once encoded). The images must be of one size.
pub fn difference_image(
    actual: &FloatImage,
    expected: &FloatImage,
    scale: f64,
) -> Result<FloatImage> {
    if (actual.width, actual.height) != (expected.width, expected.height)
        || actual.pixels.len() != expected.pixels.len()
    {
        return Err(Error::invalid("the images differ in size"));
    }
    Ok(FloatImage {
        width: actual.width,
        height: actual.height,
        pixels: actual
            .pixels
            .iter()
            .zip(&expected.pixels)
            .map(|(a, e)| {
                let d = |c: usize| {
                    let d = f64::from((a[c] - e[c]).abs());
                    if d.is_nan() {
                        f32::INFINITY
                    } else {
                        (d * scale) as f32
                    }
                };
                [d(0), d(1), d(2), 1.0]
            })
            .collect(),
    })
}

/// Compares, and on failure writes `NAME-actual.png`, `NAME-expected.png` (opaque RGB) and
/// `NAME-diff.png` (the difference scaled so that 1 is the largest threshold) into `dir`, and
/// returns [`Error::ImagesDiffer`] naming them.
pub fn check_images(
    name: &str,
    actual: &FloatImage,
    expected: &FloatImage,
    bounds: &CompareBounds,
    dir: &Path,
) -> Result<Comparison> {
    check_images_within(name, actual, expected, bounds, None, dir)
}

/// [`check_images`] with [`compare_within`]'s per-pixel allowance.
pub fn check_images_within(
    name: &str,
    actual: &FloatImage,
    expected: &FloatImage,
    bounds: &CompareBounds,
    allowance: Option<&FloatImage>,
    dir: &Path,
) -> Result<Comparison> {
    let comparison = compare_within(actual, expected, bounds, allowance)?;
    if comparison.within(bounds) {
        return Ok(comparison);
    }
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::file(dir, format!("cannot create the directory: {e}")))?;
    let largest = bounds
        .threshold
        .iter()
        .copied()
        .filter(|t| t.is_finite())
        .fold(0.0, f64::max);
    let scale = if largest > 0.0 { 1.0 / largest } else { 1.0 };
    let mut files = Vec::new();
    for (suffix, image) in [
        ("actual", actual.clone()),
        ("expected", expected.clone()),
        ("diff", difference_image(actual, expected, scale)?),
    ] {
        let path = dir.join(format!("{name}-{suffix}.png"));
        image.write_png(&path, PngAlpha::Opaque)?;
        files.push(path);
    }
    Err(Error::ImagesDiffer {
        name: name.to_owned(),
        summary: comparison.summary(),
        bounds: format!("{bounds:?}"),
        files,
    })
}

/// The largest colour channel among `tf`'s points (so anywhere, piecewise linear as it is).
fn brightest_colour(tf: &crate::transfer::TransferFunction) -> f64 {
    tf.points()
        .iter()
        .flat_map(|p| p.rgba[..3].to_vec())
        .fold(0.0, f64::max)
}

/// Raises `bound`, per pixel and channel, to `|a - b|` where that is more.
fn raise_to_difference(bound: &mut FloatImage, a: &FloatImage, b: &FloatImage) {
    for ((slot, x), y) in bound.pixels.iter_mut().zip(&a.pixels).zip(&b.pixels) {
        for c in 0..4 {
            slot[c] = slot[c].max((x[c] - y[c]).abs());
        }
    }
}

/// Each pixel's largest value over its 3x3 neighbourhood, per channel.
fn dilate(image: &FloatImage) -> FloatImage {
    let (w, h) = (image.width as i64, image.height as i64);
    let at = |x: i64, y: i64| image.pixels[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize];
    let pixels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let mut best = [0.0f32; 4];
            for (dx, dy) in (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))) {
                let p = at(x + dx, y + dy);
                for c in 0..4 {
                    best[c] = best[c].max(p[c]);
                }
            }
            best
        })
        .collect();
    FloatImage {
        pixels,
        ..image.clone()
    }
}

/// The files [`check_images`] writes for `name` into `dir`.
pub fn failure_files(name: &str, dir: &Path) -> [PathBuf; 3] {
    ["actual", "expected", "diff"].map(|suffix| dir.join(format!("{name}-{suffix}.png")))
}

/// What a GPU method may differ from the CPU reference by on one scene, term by term: the
/// approximations the method is documented to make (docs/MODEL.md, "Where we chose") and the
/// precision the device reports, each evaluated on the scene itself.
///
/// Per pixel:
/// - `sampling`: the discretisation error at the method's step `h`, estimated by halving on the
///   reference, `4 |R(h) - R(h/2)|` widened to the pixel's neighbours (the render's own error,
///   the reference's, and slicing's plane-aligned segments);
/// - `first and last segments`: how much the reference at `h` changes when each ray's first and
///   last segments are sampled at either end rather than the middle (the methods' grids of
///   planes or steps put those samples anywhere in them), widened to the neighbours;
/// - `grid phase`: how much it changes when each ray's grid of segments is moved by a quarter,
///   a half or three quarters of a step (the methods' grids do not start at the entry; first
///   order where the field jumps), widened to the neighbours;
/// - `features thinner than the step`: one step's opacity of the densest colour where the ray
///   crosses two jumps of the field less than `h` apart;
/// - `span ends in f32`: the device's rounding of the span's ends;
/// - `filtering and table`: [`device_allowance`] (trilinear weights rounded to the device's
///   `subTexelPrecisionBits`, an 8-bit volume's filtering stages in 8 bits, classification
///   through the transfer table, and precomputed gradients interpolated from voxel centres,
///   all emulated in the reference), widened to the pixel's neighbours;
/// - `early termination` (ray casters, where the pixel's opacity, within the terms above, may
///   reach the threshold): `(1 - threshold)` of the brightest colour plus what lies behind;
/// - `framebuffer rounding`: `3 sqrt(n)` half-units in the last place of the pixel's value
///   (rgba8: of 1) for `n` blends into the framebuffer.
///
/// For every pixel: f32 arithmetic.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorBudget {
    /// The varying terms' sum per pixel and channel.
    pub per_pixel: FloatImage,
    /// The varying terms' largest values, by name.
    pub varying: Vec<(&'static str, f64)>,
    /// The uniform terms, by name.
    pub uniform: Vec<(&'static str, f64)>,
}

impl ErrorBudget {
    /// The allowed difference at pixel `index`, channel `c`.
    pub fn allowed(&self, index: usize, c: usize) -> f64 {
        let uniform: f64 = self.uniform.iter().map(|(_, v)| v).sum();
        let varying = self
            .per_pixel
            .pixels
            .get(index)
            .and_then(|p| p.get(c))
            .copied()
            .unwrap_or(0.0);
        f64::from(if varying.is_nan() { 0.0 } else { varying }) + uniform
    }

    /// The pixels of `actual` whose difference from `reference` exceeds the budget on some
    /// channel (NaN always does).
    /// Images of another size than the budget's fail everywhere.
    pub fn failing_pixels(&self, actual: &FloatImage, reference: &FloatImage) -> usize {
        let size = self.per_pixel.pixels.len();
        if actual.pixels.len() != size || reference.pixels.len() != size {
            return size.max(actual.pixels.len());
        }
        actual
            .pixels
            .iter()
            .zip(&reference.pixels)
            .enumerate()
            .filter(|(index, (a, e))| {
                (0..4).any(|c| {
                    let d = (f64::from(a[c]) - f64::from(e[c])).abs();
                    d.is_nan() || d > self.allowed(*index, c)
                })
            })
            .count()
    }
}

/// What the device's reported filtering precision and the GPU's lookup tables may make of the
/// reference `exact` (rendered with `options`), per pixel: the largest difference from it of
/// the reference again with trilinear weights truncated or rounded to `subTexelPrecisionBits`
/// and, for an 8-bit volume, each filtering stage in 8 bits (truncated or rounded, as
/// fixed-point UNORM8 filtering gives it: lavapipe does); with classification through the
/// transfer table (an 8-bit classified volume likewise, stored and filtered in 8 bits); and,
/// with `precomputed_gradients`, gradients interpolated from voxel
/// centres. (`mipmapPrecisionBits` does not enter: every texture has one level.) Under
/// pre-interpolative classification `options.pre_classified` says how the classified voxels
/// are stored. Not modelled: a table or gradient volume stored in 16-bit floats by a device
/// (ours are 32-bit).
pub fn device_allowance(
    ctx: &crate::vulkan::Context,
    (volume, tf, camera): (
        &crate::volume::Volume,
        &crate::transfer::TransferFunction,
        &crate::camera::Camera,
    ),
    compositing: crate::model::Compositing,
    (options, exact): (&crate::reference::ReferenceOptions, &FloatImage),
    precomputed_gradients: bool,
) -> Result<FloatImage> {
    use crate::volume::{WeightPrecision, WeightRounding};
    let bits = ctx.limits().sub_texel_precision_bits;
    let mut allowance = FloatImage::filled(exact.width, exact.height, [0.0; 4]);
    // An 8-bit volume may also be filtered in 8 bits (the format's precision).
    let eight_bit = matches!(volume.data(), crate::volume::VoxelData::U8(_))
        || options.pre_classified == Some(Some(crate::model::ClassifiedFormat::Rgba8));
    let ways = [WeightRounding::Truncate, WeightRounding::Nearest];
    let stages: &[Option<WeightRounding>] = if eight_bit {
        &[
            None,
            Some(WeightRounding::Truncate),
            Some(WeightRounding::Nearest),
        ]
    } else {
        &[None]
    };
    let roundings = ways
        .into_iter()
        .flat_map(|w| stages.iter().map(move |&s| (w, s)));
    for (rounding, eight_bit_stages) in roundings {
        let emulated = crate::reference::render_reference(
            volume,
            tf,
            camera,
            compositing,
            &crate::reference::ReferenceOptions {
                weight_precision: Some(WeightPrecision {
                    bits,
                    rounding,
                    eight_bit_stages,
                }),
                table_size: Some(crate::transfer::texture::table_size_for(ctx)),
                precomputed_gradients,
                ..options.clone()
            },
        )?;
        raise_to_difference(&mut allowance, &emulated, exact);
    }
    Ok(allowance)
}

/// The longest distance between a method's samples along the scene camera's rays where it is
/// one for the whole view: its step, or for object-aligned slicing the step over the smallest
/// cosine between a ray (the corner and central ones) and the stack's axis.
fn longest_sample_spacing(scene: &crate::scene::Scene, half: glam::DVec3) -> f64 {
    let step = scene.render.sampling.step(half);
    if scene.render.method != crate::model::Method::Slice2d {
        return step;
    }
    let camera = &scene.camera;
    let axis = crate::render::slicing::stack_axis(camera.frame().forward);
    let (w, h) = (camera.width - 1, camera.height - 1);
    let smallest_cosine = [(0, 0), (w, 0), (0, h), (w, h), (w / 2, h / 2)]
        .into_iter()
        .map(|(x, y)| camera.ray(x, y).direction.normalize()[axis].abs())
        .fold(1.0f64, f64::min);
    step / smallest_cosine.max(1e-3)
}

/// View-aligned slicing's planes are `step` apart along the view direction, so `step / |cos|`
/// along a ray at an angle to it: the reference's segments are cut so for slice3d (whose
/// orthographic rays run along that direction).
fn slicing_axis(scene: &crate::scene::Scene) -> Option<glam::DVec3> {
    (scene.render.method == crate::model::Method::Slice3d).then(|| scene.camera.frame().forward)
}

/// Where a pixel's ray crosses a feature thinner than the step `h`, what a method may make of
/// it: the field jumps (by half its range or more between two samples `fine` apart: a window
/// with lo = hi, a step in the data) twice within `h`, so that a grid of samples `h` apart
/// misses the sliver between or gives it a whole step. That costs up to one step's opacity of
/// the densest colour, `1 - exp(-kappa_max h)` of the brightest (for MIP and MinIP, the
/// brightest), on those pixels alone.
fn features_thinner_than(
    scene: &crate::scene::Scene,
    volume: &crate::volume::Volume,
    h: f64,
    fine: f64,
) -> FloatImage {
    use crate::transfer::{opacity_of_depth, optical_depth_per_unit};
    let camera = &scene.camera;
    let tf = &scene.transfer;
    let brightest = brightest_colour(tf).max(1.0);
    let densest = tf.points().iter().map(|p| p.rgba[3]).fold(0.0, f64::max);
    let weight = if scene.render.compositing.is_extremum() {
        1.0
    } else {
        opacity_of_depth(optical_depth_per_unit(densest) / tf.opacity_unit() * h)
    };
    let half = volume.half_extent();
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    for (index, pixel) in image.pixels.iter_mut().enumerate() {
        let (x, y) = (index as u32 % camera.width, index as u32 / camera.width);
        let ray = camera.ray(x, y);
        let Some((t0, t1)) = crate::camera::intersect_box(&ray, half) else {
            continue;
        };
        let s_at = |t: f64| volume.sample((ray.origin + t * ray.direction + half) / (2.0 * half));
        // At most the reference's own count of segments over the box's diagonal.
        let count =
            (((t1 - t0) / fine).ceil() as u64).min(crate::reference::MAX_SEGMENTS_PER_RAY as u64);
        let mut previous = s_at(t0);
        let mut last_jump: Option<f64> = None;
        for i in 1..=count {
            let t = (t0 + i as f64 * fine).min(t1);
            let s = s_at(t);
            if (s - previous).abs() >= 0.5 {
                if last_jump.is_some_and(|j| t - j < h) {
                    let colour = weight * brightest;
                    *pixel = [colour, colour, colour, weight].map(|v| v as f32);
                    break;
                }
                last_jump = Some(t);
            }
            previous = s;
        }
    }
    image
}

/// What rounding a ray's entry and exit in f32 costs, per pixel, as opacity: the device finds
/// them `t` along the ray to a few units in the last place of `t` (8 of the span plus the
/// box's diagonal here: every method measures `t` from a point at the box), which moves the
/// optical depth by the extinction there times as much. It matters where the box's faces are
/// not empty (a volume one voxel thick, a rod), on short spans; it is 0 for MIP and MinIP,
/// whose samples do not weigh the span's length.
fn span_ends_in_f32(scene: &crate::scene::Scene, volume: &crate::volume::Volume) -> FloatImage {
    use crate::transfer::optical_depth_per_unit;
    let camera = &scene.camera;
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    if scene.render.compositing.is_extremum() {
        return image;
    }
    let half = volume.half_extent();
    // The methods measure `t` from a point at the box (the sample, the entry, or where the
    // ray crosses the plane through the box's centre), not from a far eye.
    let diagonal = 2.0 * half.length();
    let tf = &scene.transfer;
    // What the opacity weighs: the brightest colour, or what lies behind (at most 1 here).
    let brightest = brightest_colour(tf).max(1.0);
    let extinction = |ray: &crate::camera::Ray, t: f64| {
        let p = ray.origin + t * ray.direction;
        let s = volume.sample((p + half) / (2.0 * half));
        optical_depth_per_unit(tf.evaluate(s)[3]) / tf.opacity_unit()
    };
    for (index, pixel) in image.pixels.iter_mut().enumerate() {
        let (x, y) = (index as u32 % camera.width, index as u32 / camera.width);
        let ray = camera.ray(x, y);
        if let Some((t0, t1)) = crate::camera::intersect_box(&ray, half) {
            let rounding = 8.0 * f64::from(f32::EPSILON) * (t1 - t0 + diagonal);
            let opacity = ((extinction(&ray, t0) + extinction(&ray, t1)) * rounding).min(1.0);
            let colour = opacity * brightest;
            *pixel = [colour, colour, colour, opacity].map(|v| v as f32);
        }
    }
    image
}

/// A GPU render of a scene checked against the CPU reference.
#[derive(Clone, Debug)]
pub struct ReferenceCheck {
    pub rendered: crate::headless::Rendered,
    pub reference: FloatImage,
    pub budget: ErrorBudget,
    /// RMSE, max, PSNR of the render against the reference; `failing` counts the pixels
    /// over the budget (and `rmse_passing` is over every pixel).
    pub comparison: Comparison,
}

/// Renders `scene` with its (GPU) method, renders the CPU reference, derives the method's
/// [`ErrorBudget`] on this scene and device, and compares. Pixels over the budget fail; 0.1 %
/// of them may (as docs/MODEL.md §8's `render.tolerance` counts; the sampling term is an estimate), or
/// four per `[[opaque]]` quad where that is more (edges rasterisation puts on the other side).
/// Shadowed and jittered scenes are refused: the budget has no term for them. On failure the actual, expected and difference images (the difference over the
/// budget) go to `dir` as in [`check_images`] and the error is [`Error::ImagesDiffer`].
pub fn check_against_reference(
    ctx: &crate::vulkan::Context,
    scene: &crate::scene::Scene,
    volume: &crate::volume::Volume,
    name: &str,
    dir: &Path,
) -> Result<ReferenceCheck> {
    use crate::headless::{reference_options, render_scene};
    use crate::reference::render_reference;

    if !scene.render.method.runs_on_gpu() {
        return Err(Error::invalid(
            "check_against_reference checks a GPU method against the reference",
        ));
    }
    // What the budget does not model is refused rather than checked loosely.
    if scene.shadow.is_some() || scene.render.jitter {
        return Err(Error::invalid(
            "check_against_reference has no error budget for shadows (the light buffer) or jittered rays",
        ));
    }
    let rendered = render_scene(Some(ctx), scene, volume)?;
    let exact_options = reference_options(scene, volume);
    let reference_with = |options: &crate::reference::ReferenceOptions| {
        render_reference(
            volume,
            &scene.transfer,
            &scene.camera,
            scene.render.compositing,
            options,
        )
    };
    let mut exact = reference_with(&exact_options)?;
    if scene.render.framebuffer == crate::target::TargetFormat::Rgba8 {
        // An 8-bit target holds [0, 1].
        for p in &mut exact.pixels {
            *p = p.map(|v| v.clamp(0.0, 1.0));
        }
    }
    let [sampling, ends, phases, slivers] =
        discretisation_terms(scene, volume, (&exact_options, &exact), &reference_with)?;
    let precomputed = scene
        .shading
        .as_ref()
        .is_some_and(|s| s.gradients == crate::model::Gradients::Precomputed);
    // The device's variants store classified voxels as the scene's format does.
    let device_options = crate::reference::ReferenceOptions {
        pre_classified: scene.pre_classification()?.map(Some),
        ..exact_options.clone()
    };
    let filtering = device_allowance(
        ctx,
        (volume, &scene.transfer, &scene.camera),
        scene.render.compositing,
        (&device_options, &exact),
        precomputed,
    )?;
    let ends_in_f32 = dilate(&span_ends_in_f32(scene, volume));
    let mut per_pixel = FloatImage::filled(exact.width, exact.height, [0.0; 4]);
    let mut varying: Vec<(&'static str, f64)> = Vec::new();
    // Where the device rounds is not where the emulation does, sample by sample: the
    // emulated difference is widened to the pixel's neighbours as the sampling term is.
    let filtering = dilate(&filtering);
    for (term, image) in [
        ("sampling", &sampling),
        ("first and last segments", &ends),
        ("grid phase", &phases),
        ("features thinner than the step", &slivers),
        ("filtering and table", &filtering),
        ("span ends in f32", &ends_in_f32),
    ] {
        let mut largest = 0.0f64;
        for (slot, d) in per_pixel.pixels.iter_mut().zip(&image.pixels) {
            for c in 0..4 {
                slot[c] += d[c];
                largest = largest.max(f64::from(d[c]));
            }
        }
        varying.push((term, largest));
    }
    let brightest =
        termination_and_rounding(scene, &rendered, &exact, &mut per_pixel, &mut varying);
    let uniform = vec![("f32 arithmetic", 1e-5 * brightest)];
    let budget = ErrorBudget {
        per_pixel,
        varying,
        uniform,
    };
    let image = &rendered.image;
    let plain = compare(image, &exact, &CompareBounds::uniform(f64::INFINITY))?;
    let failing = budget.failing_pixels(image, &exact);
    let comparison = Comparison { failing, ..plain };
    // As docs/MODEL.md §8's `render.tolerance` counts: 99.9 % of the pixels, and four pixels per opaque
    // quad for edges that rasterisation puts on the other side.
    let allowed = (comparison.pixels / 1000).max(4 * scene.opaque.len());
    if failing > allowed {
        return Err(over_budget(
            (name, dir),
            (image, &exact),
            &budget,
            &comparison,
            allowed,
        )?);
    }
    Ok(ReferenceCheck {
        rendered,
        reference: exact,
        budget,
        comparison,
    })
}

/// The reference rendered with `options` (the scene's volume, transfer function, camera and
/// compositing).
type ReferenceWith<'a> = dyn Fn(&crate::reference::ReferenceOptions) -> Result<FloatImage> + 'a;

/// The budget's terms for sampling along rays, each per pixel and widened to its neighbours:
/// the discretisation at the method's step, its first and last segments, its grid's phase and
/// features thinner than a step.
fn discretisation_terms(
    scene: &crate::scene::Scene,
    volume: &crate::volume::Volume,
    (exact_options, exact): (&crate::reference::ReferenceOptions, &FloatImage),
    reference_with: &ReferenceWith<'_>,
) -> Result<[FloatImage; 4]> {
    let method_step = longest_sample_spacing(scene, volume.half_extent());
    // The discretisation error at the method's step h, by halving: E(h) ~ 4/3 |R(h) - R(h/2)|
    // for a second-order rule. The render is off the integral by E(h), the reference (whose
    // step is at most h) by at most as much again, and slicing's plane-aligned segments by
    // about as much as a ray's own: 4 |R(h) - R(h/2)|, widened to the pixel's neighbours,
    // where the estimate may vanish by chance.
    let sampled = crate::reference::ReferenceOptions {
        step_axis: slicing_axis(scene),
        ..exact_options.clone()
    };
    let at_step = |step: f64| {
        reference_with(&crate::reference::ReferenceOptions {
            step,
            ..sampled.clone()
        })
    };
    let coarse = if sampled == *exact_options && method_step == exact_options.step {
        exact.clone()
    } else {
        at_step(method_step)?
    };
    let fine = at_step(0.5 * method_step)?;
    let halving = FloatImage {
        pixels: coarse
            .pixels
            .iter()
            .zip(&fine.pixels)
            .map(|(c, f)| std::array::from_fn(|k| 4.0 * (c[k] - f[k]).abs()))
            .collect(),
        ..coarse.clone()
    };
    let sampling = dilate(&halving);
    // The methods sample a ray's first and last segments where their grids of planes or
    // steps fall, not at the segments' middles: a first-order error in the segment's length,
    // which halving does not see where a ray's whole span is one segment (a box thinner than
    // the step, a silhouette). It is at most what moving those samples to either end changes.
    let shifted = |end_shift: f64| {
        reference_with(&crate::reference::ReferenceOptions {
            step: method_step,
            end_shift,
            ..sampled.clone()
        })
    };
    let mut ends = FloatImage::filled(coarse.width, coarse.height, [0.0; 4]);
    for end_shift in [-0.5, 0.5] {
        raise_to_difference(&mut ends, &shifted(end_shift)?, &coarse);
    }
    let ends = dilate(&ends);
    // Nor are the methods' grids where the reference's starts (at each ray's entry): where
    // the field is not smooth (a window with lo = hi, a step in the transfer function), a
    // surface crossed within a step weighs by where the grid falls, first order in the step
    // (smooth fields: the grid's phase moves the result by about the end term above). Bounded
    // by the reference's spread over grids a quarter, a half and three quarters of a step
    // back.
    let mut phases = FloatImage::filled(coarse.width, coarse.height, [0.0; 4]);
    for phase in [0.25, 0.5, 0.75] {
        let moved = reference_with(&crate::reference::ReferenceOptions {
            step: method_step,
            phase,
            ..sampled.clone()
        })?;
        raise_to_difference(&mut phases, &moved, &coarse);
    }
    let phases = dilate(&phases);
    let slivers = dilate(&features_thinner_than(
        scene,
        volume,
        method_step,
        exact_options.step,
    ));
    Ok([sampling, ends, phases, slivers])
}

/// Adds early termination and framebuffer rounding to `per_pixel` (and their largest to
/// `varying`); returns the brightest light a pixel can hold, at least 1.
fn termination_and_rounding(
    scene: &crate::scene::Scene,
    rendered: &crate::headless::Rendered,
    exact: &FloatImage,
    per_pixel: &mut FloatImage,
    varying: &mut Vec<(&'static str, f64)>,
) -> f64 {
    use crate::model::Method;
    let brightest_colour = brightest_colour(&scene.transfer);
    let brightest_behind = scene
        .opaque
        .iter()
        .flat_map(|q| q.color)
        .chain(scene.render.background)
        .fold(0.0, f64::max);
    let brightest = (brightest_colour + brightest_behind).max(1.0);
    let caster = matches!(rendered.method, Method::Raycast | Method::RaycastMultipass);
    let terminates = scene.render.compositing.is_emission_absorption()
        || scene.render.compositing == crate::model::Compositing::XRay;
    let threshold = scene.render.early_termination;
    // A ray stops early only where its opacity reaches the threshold; it then drops the rest
    // of the ray, at most (1 - threshold) of the brightest colour plus what is behind.
    let termination = if caster && terminates && threshold < 1.0 {
        (1.0 - threshold) * brightest
    } else {
        0.0
    };
    // Each blend into the framebuffer rounds to half a unit in the last place of the value
    // (float formats: relative; rgba8: absolute). The rounding errors of many blends are
    // independent in sign: three standard deviations of their sum, 3 sqrt(n) of them.
    let (half_ulp, relative) = scene.render.framebuffer.half_ulp();
    let blends = f64::from(rendered.slices.unwrap_or(1) + 1);
    let rounding_scale = 3.0 * blends.sqrt() * half_ulp;
    let (mut largest_termination, mut largest_rounding) = (0.0f64, 0.0f64);
    for (slot, e) in per_pixel.pixels.iter_mut().zip(&exact.pixels) {
        // Where the render's opacity, within what the other terms allow it, may reach it.
        let stops = termination > 0.0 && f64::from(e[3] + slot[3]) + 1e-3 >= threshold;
        let term = if stops { termination } else { 0.0 };
        largest_termination = largest_termination.max(term);
        for c in 0..4 {
            let value = if relative {
                f64::from(e[c].abs()).max(2.0f64.powi(-14))
            } else {
                1.0
            };
            let rounding = rounding_scale * value;
            largest_rounding = largest_rounding.max(rounding);
            slot[c] += (term + rounding) as f32;
        }
    }
    varying.push(("early termination", largest_termination));
    varying.push(("framebuffer rounding", largest_rounding));
    brightest
}

/// The error of a check over its budget, with the render, the reference and each pixel's
/// error in multiples of its budget written beside `name` in `dir`.
fn over_budget(
    (name, dir): (&str, &Path),
    (image, exact): (&FloatImage, &FloatImage),
    budget: &ErrorBudget,
    comparison: &Comparison,
    allowed: usize,
) -> Result<Error> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Error::file(dir, format!("cannot create the directory: {e}")))?;
    // Each pixel's error per channel in multiples of its budget.
    let ratios: Vec<[f64; 4]> = image
        .pixels
        .iter()
        .zip(&exact.pixels)
        .enumerate()
        .map(|(index, (a, e))| {
            std::array::from_fn(|c| {
                f64::from((a[c] - e[c]).abs()) / budget.allowed(index, c).max(1e-12)
            })
        })
        .collect();
    let over_budget = FloatImage {
        pixels: ratios
            .iter()
            .map(|r| [r[0] as f32, r[1] as f32, r[2] as f32, 1.0])
            .collect(),
        ..image.clone()
    };
    let files = failure_files(name, dir);
    for (path, picture) in files.iter().zip([image, exact, &over_budget]) {
        picture.write_png(path, PngAlpha::Opaque)?;
    }
    // The worst pixel, alpha included.
    let (worst, ratio) = ratios
        .iter()
        .map(|r| r.iter().copied().fold(0.0, f64::max))
        .enumerate()
        .fold(
            (0, 0.0),
            |best, next| if next.1 > best.1 { next } else { best },
        );
    let width = image.width as usize;
    Ok(Error::ImagesDiffer {
        name: name.to_owned(),
        summary: format!(
            "{}; the worst pixel, ({}, {}), is {ratio:.2} times its budget",
            comparison.summary(),
            worst % width,
            worst / width
        ),
        bounds: format!(
            "the error budget {:?} + {:?} ({allowed} pixels may exceed it)",
            budget.varying, budget.uniform
        ),
        files: files.to_vec(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(values: &[[f32; 4]]) -> FloatImage {
        FloatImage {
            width: values.len() as u32,
            height: 1,
            pixels: values.to_vec(),
        }
    }

    #[test]
    fn a_pfm_reads_bottom_row_first_in_its_byte_order() {
        // 2x2 colour, little-endian: bottom row (0, 1) then top row (2, 3) by red.
        let mut file = b"PF\n2 2\n-1.0\n".to_vec();
        for red in [0.0f32, 1.0, 2.0, 3.0] {
            for v in [red, 0.5, 0.25] {
                file.extend_from_slice(&v.to_le_bytes());
            }
        }
        let loaded = decode_pfm(&file).expect("valid");
        let reds: Vec<f32> = loaded.image.pixels.iter().map(|p| p[0]).collect();
        assert_eq!(reds, [2.0, 3.0, 0.0, 1.0]);
        assert_eq!(loaded.image.pixels[0], [2.0, 0.5, 0.25, 1.0]);
        let mut big_endian = b"Pf 1 1 1\n".to_vec();
        big_endian.extend_from_slice(&0.75f32.to_be_bytes());
        assert_eq!(
            decode_pfm(&big_endian).expect("grey").image.pixels[0],
            [0.75, 0.75, 0.75, 1.0]
        );
        assert!(decode_pfm(b"PF 2 2 -1\n1234")
            .unwrap_err()
            .contains("needs 48 bytes"));
        assert!(decode_pfm(b"P6 2 2 -1\n").unwrap_err().contains("magic"));
        assert!(decode_pfm(b"PF 0 2 -1\n").unwrap_err().contains("size"));
    }

    #[test]
    fn numbers_by_hand() {
        let expected = image(&[[0.0; 4], [0.5; 4], [1.0; 4], [0.25; 4]]);
        let mut actual = expected.clone();
        actual.pixels[1][0] = 0.6; // 0.1 off in red
        actual.pixels[3][3] = 0.0; // 0.25 off in alpha
        let bounds = CompareBounds::uniform(0.2);
        let c = compare(&actual, &expected, &bounds).expect("same size");
        assert_eq!(c.failing, 1);
        assert!((c.max_abs - 0.25).abs() < 1e-7);
        let mse = (0.1f64.powi(2) + 0.25f64.powi(2)) / 16.0;
        assert!((c.rmse - mse.sqrt()).abs() < 1e-7);
        assert!((c.rmse_passing - (0.1f64.powi(2) / 12.0).sqrt()).abs() < 1e-7);
        assert!((c.psnr + 10.0 * mse.log10()).abs() < 1e-4);
        assert!(!c.within(&bounds));
        assert!(c.within(&bounds.with_failing_pixels(1)));
        assert!(c.within(&bounds.with_failing_fraction(0.25)));
        assert!(!c.within(&bounds.with_failing_fraction(0.2)));
        assert!(!c.within(&bounds.with_failing_pixels(1).with_rmse(0.01)));
        // Without alpha the alpha error is not seen.
        let rgb = compare(&actual, &expected, &bounds.without_alpha()).expect("same size");
        assert_eq!(rgb.failing, 0);
        let same = compare(&expected, &expected, &bounds).expect("same size");
        assert_eq!(same.psnr, f64::INFINITY);
        assert_eq!(
            same.summary(),
            "rmse=0.000000e0 max_abs=0.000000e0 psnr=inf failing=0/4"
        );
        assert!(compare(&expected, &image(&[[0.0; 4]]), &bounds).is_err());
        let mut nan = expected.clone();
        nan.pixels[0][1] = f32::NAN;
        assert_eq!(compare(&nan, &expected, &bounds).expect("sizes").failing, 1);
    }

    #[test]
    fn a_check_over_its_budget_names_the_worst_pixel_and_writes_its_images() {
        let dir = std::env::temp_dir().join(format!("dvr-budget-{}", std::process::id()));
        let exact = image(&[
            [0.5, 0.5, 0.5, 1.0],
            [0.5, 0.5, 0.5, 1.0],
            [0.5, 0.5, 0.5, 1.0],
        ]);
        let mut actual = exact.clone();
        actual.pixels[2][1] = 0.8;
        let budget = ErrorBudget {
            per_pixel: FloatImage::filled(3, 1, [0.1; 4]),
            varying: vec![("sampling", 0.1)],
            uniform: vec![],
        };
        let comparison = compare(&actual, &exact, &CompareBounds::uniform(0.1)).expect("sizes");
        let error = over_budget(("budget", &dir), (&actual, &exact), &budget, &comparison, 0)
            .expect("written");
        let text = error.to_string();
        assert!(matches!(error, Error::ImagesDiffer { .. }), "{text}");
        assert!(
            text.contains("the worst pixel, (2, 0), is 3.00 times its budget"),
            "{text}"
        );
        for path in failure_files("budget", &dir) {
            assert!(load_image(&path).is_ok(), "{}", path.display());
        }
        // The third image holds each channel's error in budgets: 3 in green at (2, 0).
        let ratios = load_image(&failure_files("budget", &dir)[2]).expect("ratios");
        assert_eq!(ratios.image.get(2, 0)[1], 1.0, "clamped to the PNG's 1");
        assert_eq!(ratios.image.get(0, 0)[1], 0.0);
    }

    #[test]
    fn failures_write_the_three_images_and_loading_reads_them_back() {
        let dir = std::env::temp_dir().join(format!("dvr-testing-{}", std::process::id()));
        let expected = image(&[[0.0, 0.0, 0.0, 1.0], [1.0, 1.0, 1.0, 1.0]]);
        let actual = image(&[[0.0, 0.0, 0.0, 1.0], [0.0, 1.0, 1.0, 1.0]]);
        let error = check_images(
            "case",
            &actual,
            &expected,
            &CompareBounds::uniform(0.1),
            &dir,
        )
        .expect_err("one pixel is off by 1");
        assert!(matches!(error, Error::ImagesDiffer { .. }), "{error}");
        for path in failure_files("case", &dir) {
            let loaded = load_image(&path).expect("written");
            assert!(!loaded.has_alpha);
            assert_eq!((loaded.image.width, loaded.image.height), (2, 1));
        }
        let diff = load_image(&failure_files("case", &dir)[2]).expect("diff");
        // Red is off by 1, ten times the threshold: clamped to 1 in the PNG.
        assert_eq!(diff.image.pixels[1], [1.0, 0.0, 0.0, 1.0]);
        let exr = dir.join("float.exr");
        let hdr = image(&[[2.5, -0.5, 0.25, 0.5]]);
        hdr.write_exr(&exr).expect("exr");
        let loaded = load_image(&exr).expect("exr back");
        assert!(loaded.has_alpha);
        assert_eq!(loaded.image, hdr);
        assert!(load_image(&dir.join("absent.png")).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}

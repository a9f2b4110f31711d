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
pub use crate::headless::accuracy::budget::{device_allowance, ErrorBudget};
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

/// The files [`check_images`] writes for `name` into `dir`.
pub fn failure_files(name: &str, dir: &Path) -> [PathBuf; 3] {
    ["actual", "expected", "diff"].map(|suffix| dir.join(format!("{name}-{suffix}.png")))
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

    if !scene.render.method.row().runs_on_gpu() {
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
    let budget = ErrorBudget::of_render(
        ctx,
        (scene, volume),
        &rendered,
        (&exact_options, &exact),
        &reference_with,
    )?;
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

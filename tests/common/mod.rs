//! Test harness: a validated Vulkan context per test, a zero-validation-error check, seeded
//! data, and image comparison that writes `-actual.png`/`-expected.png`/`-diff.png` on failure.
#![allow(dead_code)]

use std::path::PathBuf;
#[cfg(feature = "cli")]
use std::{
    path::Path,
    process::{Command, Output},
};

use dvr::camera::{Camera, Projection};
use dvr::model::Compositing;
use dvr::output::FloatImage;
use dvr::reference::ReferenceOptions;
use dvr::scene::Scene;
use dvr::testing::{
    check_images, check_images_within, compare, device_allowance, CompareBounds, FailBudget,
};
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::transfer::TransferFunction;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::Volume;
use dvr::vulkan::Context;
use glam::DVec3;

mod shared;
pub use shared::*;

/// A small deterministic generator (SplitMix64), so failures reproduce.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`.
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Where tests write their images.
pub fn output_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("images");
    std::fs::create_dir_all(&dir).expect("create test output dir");
    dir
}

/// What a comparison measured (`dvr::testing::Comparison`).
pub type ImageError = dvr::testing::Comparison;

/// Bounds of a comparison in the manner of the Vulkan CTS: one threshold for every channel, a
/// bounded count of pixels over it, and an RMSE bound on the pixels within it; the tests' short
/// form of `dvr::testing::CompareBounds`.
#[derive(Clone, Copy, Debug)]
pub struct Bounds {
    pub threshold: f64,
    pub max_failing_pixels: usize,
    pub rmse: f64,
    /// Compare alpha as well as RGB.
    pub alpha: bool,
}

impl Bounds {
    pub fn compare_bounds(&self) -> CompareBounds {
        CompareBounds {
            threshold: [self.threshold; 4],
            failing: FailBudget::Count(self.max_failing_pixels),
            rmse: Some(self.rmse),
            alpha: self.alpha,
        }
    }
}

pub fn measure(actual: &FloatImage, expected: &FloatImage, bounds: &Bounds) -> ImageError {
    compare(actual, expected, &bounds.compare_bounds()).expect("images of one size")
}

/// Prints and asserts that `ours` ("label" against the same reference) is no further from it
/// than `factors` (RMSE, largest difference) times `theirs`, plus 1e-4 and 1e-3 for noise.
pub fn assert_no_further(
    name: &str,
    (label, ours): (&str, &dvr::testing::Comparison),
    (their_label, theirs): (&str, &dvr::testing::Comparison),
    (rmse_factor, max_factor): (f64, f64),
) {
    println!(
        "{name}: {label} {} / {their_label} {}",
        ours.summary(),
        theirs.summary()
    );
    assert!(
        ours.rmse <= rmse_factor * theirs.rmse + 1e-4
            && ours.max_abs <= max_factor * theirs.max_abs + 1e-3,
        "{name}: {label} {} against {their_label} {}",
        ours.summary(),
        theirs.summary()
    );
}

/// Compares (`dvr::testing::check_images`) and, on failure, panics with the numbers after
/// writing `name-actual.png`, `name-expected.png` and `name-diff.png` (the difference scaled
/// by 1 / threshold) to the test output directory.
pub fn assert_images_close(
    name: &str,
    actual: &FloatImage,
    expected: &FloatImage,
    bounds: &Bounds,
) -> ImageError {
    match check_images(
        name,
        actual,
        expected,
        &bounds.compare_bounds(),
        &output_dir(),
    ) {
        Ok(comparison) => {
            println!("{name}: {comparison:?} (bounds {bounds:?})");
            comparison
        }
        Err(error) => panic!("{error}"),
    }
}

/// [`assert_images_close`] against the CPU reference `expected` (rendered with `options`), the
/// bounds widened per pixel by what the device's reported filtering precision and the GPU's
/// tables may change (`dvr::testing::device_allowance`): the tests' bounds stand for the
/// method's own error, measured where filtering is exact (lavapipe), and the allowance for a
/// device with 8-bit sub-texel weights.
pub fn assert_close_to_reference(
    ctx: &Context,
    name: &str,
    (actual, expected): (&FloatImage, &FloatImage),
    (volume, tf, camera, compositing): (&Volume, &TransferFunction, &Camera, Compositing),
    (options, precomputed_gradients): (&ReferenceOptions, bool),
    bounds: &Bounds,
) -> ImageError {
    let allowance = device_allowance(
        ctx,
        (volume, tf, camera),
        compositing,
        (options, expected),
        precomputed_gradients,
    )
    .expect("device allowance");
    // The RMSE bound widens as the per-pixel one does: by the allowance's RMS.
    let channels = if bounds.alpha { 4 } else { 3 };
    let mean_square = allowance
        .pixels
        .iter()
        .flat_map(|p| p[..channels].iter().map(|v| f64::from(*v).powi(2)))
        .sum::<f64>()
        / (allowance.pixels.len() * channels).max(1) as f64;
    let widened = CompareBounds {
        rmse: Some((bounds.rmse.powi(2) + mean_square).sqrt()),
        ..bounds.compare_bounds()
    };
    match check_images_within(
        name,
        actual,
        expected,
        &widened,
        Some(&allowance),
        &output_dir(),
    ) {
        Ok(comparison) => {
            let widest = allowance
                .pixels
                .iter()
                .flatten()
                .fold(0.0f32, |m, v| m.max(*v));
            println!("{name}: {comparison:?} (bounds {bounds:?} + the device's allowance, up to {widest:.2e})");
            comparison
        }
        Err(error) => panic!("{error}"),
    }
}

/// A volume, its texture and a transfer table, uploaded for a test.
pub struct Setup {
    pub volume: Volume,
    pub texture: VolumeTexture,
    pub table: TransferTexture,
}

pub fn setup(ctx: &Context, volume: Volume, tf: &TransferFunction) -> Setup {
    let texture = VolumeTexture::upload(ctx, &volume, UploadOptions::default()).expect("upload");
    let table = TransferTexture::new(ctx, tf, table_size_for(ctx)).expect("table");
    Setup {
        volume,
        texture,
        table,
    }
}

/// The Marschner-Lobb tests' transfer function: thin layers around s = 0.5 and s = 0.75.
pub fn ml_tf() -> TransferFunction {
    TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.45, 0.2, 0.3, 0.8, 0.0],
            [0.5, 1.0, 0.6, 0.1, 0.08],
            [0.55, 1.0, 0.8, 0.4, 0.0],
            [0.72, 0.3, 0.5, 1.0, 0.0],
            [0.75, 0.5, 0.8, 1.0, 0.05],
            [0.78, 0.3, 0.5, 1.0, 0.0],
        ],
        1.0 / 256.0,
    )
    .expect("tf")
}

/// A square camera of `size` pixels at `eye` looking at `target`, up +y.
pub fn look_at(eye: [f64; 3], target: [f64; 3], projection: Projection, size: u32) -> Camera {
    Camera {
        eye: DVec3::from(eye),
        target: DVec3::from(target),
        up: DVec3::Y,
        projection,
        width: size,
        height: size,
    }
}

/// Runs the `dvr` binary in `dir` with the validation layer required (the binary needs the
/// `cli` feature).
#[cfg(feature = "cli")]
pub fn run_dvr(args: &[&str], dir: &Path) -> Output {
    dvr_command(args, dir).output().expect("run dvr")
}

/// The command [`run_dvr`] runs, for a caller to add to (environment, pipes) before it runs.
#[cfg(feature = "cli")]
pub fn dvr_command(args: &[&str], dir: &Path) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_dvr"));
    command
        .args(args)
        .current_dir(dir)
        .env("DVR_VALIDATION", "required");
    command
}

/// A small sphere scene the command-line tests render (slice3d, under, rgba32f, 48x40).
pub const SPHERE_SCENE: &str = r#"
[volume]
synthetic = "sphere"
size = [32, 32, 32]

[transfer]
points = [[0.0, 0,0,0, 0.0], [0.5, 1.0,0.5,0.2, 0.05], [1.0, 1,1,1, 0.3]]

[camera]
eye = [1.2, 0.8, 1.9]
width = 48
height = 40

[render]
method = "slice3d"
compositing = "under"
step = 0.0078125
background = [0.1, 0.1, 0.2]
framebuffer = "rgba32f"
"#;

/// Exit 2 with one line on stderr that contains `says` (and so no render was reported).
#[cfg(feature = "cli")]
pub fn assert_refused(output: &Output, case: &str, says: &str) {
    let text = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{case}: {text}");
    let lines: Vec<&str> = text.lines().filter(|l| !l.is_empty()).collect();
    assert_eq!(lines.len(), 1, "{case}: expected one line, got {text}");
    assert!(
        lines[0].contains(says),
        "{case}: {} (expected {says:?})",
        lines[0]
    );
    println!("{case}: exit 2, {}", lines[0]);
}

/// A way to make a spawned `dvr`'s writes fail that works as root and needs no special
/// filesystem.
#[cfg(feature = "cli")]
#[derive(Clone, Copy, Debug)]
pub enum WriteFault {
    /// `RLIMIT_FSIZE` in the child: a write beyond this many bytes of a file fails (EFBIG).
    FileSizeLimit(u64),
    /// Standard output is `/dev/full` (ENOSPC on every write).
    FullStdout,
}

/// [`run_dvr`] with `fault` forced on the child.
#[cfg(all(feature = "cli", unix))]
pub fn run_dvr_with_fault(args: &[&str], dir: &Path, fault: WriteFault) -> Output {
    use std::os::unix::process::CommandExt as _;
    let mut command = Command::new(env!("CARGO_BIN_EXE_dvr"));
    command
        .args(args)
        .current_dir(dir)
        .env("DVR_VALIDATION", "required");
    match fault {
        WriteFault::FileSizeLimit(bytes) => {
            // SAFETY: the closure runs in the child between fork and exec and only calls
            // setrlimit, which is async-signal-safe.
            unsafe {
                command.pre_exec(move || {
                    let limit = libc::rlimit {
                        rlim_cur: bytes as libc::rlim_t,
                        rlim_max: bytes as libc::rlim_t,
                    };
                    if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) == 0 {
                        Ok(())
                    } else {
                        Err(std::io::Error::last_os_error())
                    }
                });
            }
        }
        WriteFault::FullStdout => {
            let full = std::fs::OpenOptions::new()
                .write(true)
                .open("/dev/full")
                .expect("/dev/full");
            command.stdout(full);
        }
    }
    command.output().expect("run dvr")
}

/// Temporary files an output left in `dir` (dvr's are `.dvr-*.part`).
pub fn leftover_temporaries(dir: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .expect("read dir")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter(|name| name.ends_with(".part"))
        .collect()
}

/// An empty directory for one test's files, under `CARGO_TARGET_TMPDIR/group/name`.
pub fn scratch_dir(group: &str, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// The scene of [`sphere_scene_text`].
pub fn sphere_scene(side: u32, size: [u32; 2], render: &str, tables: &str) -> Scene {
    let text = sphere_scene_text(side, size, render, tables);
    let here = std::path::Path::new(".");
    Scene::parse(&text, here, &here.join("sphere.toml")).expect("scene")
}

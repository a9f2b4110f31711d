//! `dvr`: the command line over the library (docs/MODEL.md §8). Headless rendering of scene files to
//! PNG/EXR, a built-in demo, benchmarks and sweeps, and (with the `viewer` feature) `dvr view`,
//! an interactive window.

mod bench;
mod flags;
mod tolerance;
#[cfg(feature = "viewer")]
mod viewer;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use bench::{BenchArgs, SweepArgs};
use clap::{Parser, Subcommand};
use dvr::error::Short;
use dvr::headless::accuracy::tolerance::ToleranceChoice;
use dvr::headless::{render_scene, Rendered};
use dvr::output::file::{FileFormat, Outputs};
use dvr::output::PngAlpha;
use dvr::scene::Scene;
use dvr::testing::{difference_image, load_image, CompareBounds, FailBudget};
use dvr::volume::texture::TexelEncoding;
use dvr::vulkan::{Context, ContextDesc, ResourceReport};
use dvr::Result;
use flags::RenderFlags;

#[derive(Parser)]
#[command(name = "dvr", version, about = "A Vulkan direct volume renderer")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene file headless to PNG (and optionally EXR).
    Render {
        /// The scene (TOML, docs/MODEL.md §8).
        scene: PathBuf,
        /// Output PNG (8-bit linear RGB, the render over its background; see --png-alpha); `-`
        /// for standard output. Written whole or not at all.
        #[arg(short, long)]
        output: PathBuf,
        #[command(flatten)]
        flags: RenderFlags,
    },
    /// Render the built-in demo scene (Marschner-Lobb) to demo.png.
    Demo {
        #[arg(short, long, default_value = "demo.png")]
        output: PathBuf,
        #[command(flatten)]
        flags: RenderFlags,
    },
    /// Compare two images (PNG or EXR): print `rmse=R max_abs=M psnr=P failing=K/N`; exit 1
    /// when a bound given is exceeded.
    Compare {
        /// The image under test.
        actual: PathBuf,
        /// The image it should match.
        expected: PathBuf,
        /// A pixel fails when a channel differs by more than this (fractions of 1).
        #[arg(long)]
        max_abs: Option<f64>,
        /// Exit 1 when the RMSE over all pixels exceeds this.
        #[arg(long)]
        rmse: Option<f64>,
        /// Exit 1 when more than this fraction of the pixels fail (default 0 with --max-abs).
        #[arg(long)]
        fail_fraction: Option<f64>,
        /// Write the difference image here (scaled so 1 is --max-abs, else the largest
        /// difference).
        #[arg(long)]
        diff: Option<PathBuf>,
    },
    /// Open a scene in a window: orbit, pan and zoom with the mouse, switch settings with keys
    /// (README.md), edit the scene file to see it reloaded.
    #[cfg(feature = "viewer")]
    View {
        /// The scene (TOML, docs/MODEL.md §8).
        scene: PathBuf,
        /// The window's width instead of the camera's.
        #[arg(long)]
        width: Option<u32>,
        /// The window's height instead of the camera's.
        #[arg(long)]
        height: Option<u32>,
        /// How frames are presented.
        #[arg(long, value_enum, default_value = "fifo")]
        present: viewer::PresentChoice,
        /// Frames recorded before waiting for the oldest.
        #[arg(long, default_value_t = 2)]
        frames_in_flight: u32,
        /// Write the last frame (as `dvr render` writes its PNG) and exit.
        #[arg(long)]
        screenshot: Option<PathBuf>,
        /// Frames to render before exiting (default with --screenshot: 1; else until closed).
        #[arg(long)]
        frames: Option<u64>,
        /// Resize the window at a frame: FRAME:WIDTHxHEIGHT (repeatable; for tests).
        #[arg(long, value_parser = viewer::parse_resize_at)]
        resize_at: Vec<(u64, dvr::ash::vk::Extent2D)>,
        /// Print frame times and resident memory every 50 frames.
        #[arg(long)]
        stats: bool,
    },
    /// Describe a volume file: dims, spacing, type, value range, histogram, GPU memory.
    Info {
        /// A .nii, .nii.gz, .nrrd or .nhdr file, or a .raw file with its .json sidecar.
        file: PathBuf,
    },
    /// Time a scene's frames on the GPU, or measure the fill-rate roofline or the course's table.
    Bench {
        #[command(flatten)]
        args: BenchArgs,
    },
    /// Render every combination of --vary values; time each and measure its error against the
    /// CPU reference; write DIR/results.csv, DIR/results.json and plots.
    Sweep {
        #[command(flatten)]
        args: SweepArgs,
    },
}

// stderr lines that cannot be written (a closed or full stderr) are dropped rather than
// panicking, as the std macro of this name does.
macro_rules! eprintln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

/// Writes `text` to stdout: a closed pipe (`dvr bench S | head -1`) ends the output quietly,
/// any other write error (a full disk) is an error.
fn write_stdout(text: &str) -> Result<()> {
    use std::io::Write as _;
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(dvr::Error::invalid(format!(
            "cannot write to standard output: {e}"
        ))),
        _ => Ok(()),
    }
}

fn main() -> ExitCode {
    // A file-size limit (RLIMIT_FSIZE) makes a write fail with EFBIG, which is reported and
    // cleaned up like any other write error, rather than killing the process mid-file.
    #[cfg(unix)]
    // SAFETY: ignoring a signal has no preconditions; no handler runs.
    unsafe {
        libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
    }
    #[cfg(unix)]
    remove_temporary_files_on_signals();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // --help, --version: on stdout, whose write errors (a full disk) are errors.
        Err(error) if !error.use_stderr() => {
            return match write_stdout(&error.render().to_string()) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("dvr: {e}");
                    ExitCode::from(2)
                }
            };
        }
        Err(error) => {
            // One line, as for every other bad input; `--help` has the usage.
            let text = error.to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("dvr: {}", first.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    match run(cli.command) {
        Ok(Outcome::Done) => ExitCode::SUCCESS,
        Ok(Outcome::BoundExceeded) => ExitCode::from(1),
        Err(error) => {
            eprintln!("dvr: {error}");
            ExitCode::from(2)
        }
    }
}

/// On SIGINT, SIGTERM or SIGHUP, removes the temporary files of outputs not yet written
/// (destructors do not run when a signal ends the process), then ends as the signal would.
#[cfg(unix)]
fn remove_temporary_files_on_signals() {
    use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
    let Ok(mut signals) = signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP]) else {
        eprintln!("dvr: warning: cannot handle signals; an interrupted run may leave .part files");
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            dvr::output::file::remove_staged_files();
            let _ = signal_hook::low_level::emulate_default_handler(signal);
            std::process::exit(128 + signal);
        }
    });
}

/// How a command ended, when it did not fail: exit 0, or 1 for a compare bound exceeded.
enum Outcome {
    Done,
    BoundExceeded,
}

/// `dvr compare`: values as fractions of 1, RGB plus alpha where both images have it.
fn compare(
    actual: &Path,
    expected: &Path,
    (max_abs, rmse, fail_fraction): (Option<f64>, Option<f64>, Option<f64>),
    diff: Option<&Path>,
) -> Result<Outcome> {
    for (flag, value, most) in [
        ("--max-abs", max_abs, f64::INFINITY),
        ("--rmse", rmse, f64::INFINITY),
        ("--fail-fraction", fail_fraction, 1.0),
    ] {
        if let Some(v) = value.filter(|v| !(*v >= 0.0 && *v <= most)) {
            return Err(dvr::Error::invalid(format!(
                "{flag} {v} must be a number in [0, {most}]"
            )));
        }
    }
    if fail_fraction.is_some() && max_abs.is_none() {
        eprintln!(
            "dvr: warning: --fail-fraction without --max-abs bounds nothing (no pixel fails)"
        );
    }
    // The difference image may overwrite neither input, and is checked before either is read.
    let diff_output = diff
        .map(|path| Outputs::prepare(&[(path, FileFormat::Png)], &[actual, expected]))
        .transpose()?;
    let a = load_image(actual)?;
    let b = load_image(expected)?;
    let bounds = CompareBounds {
        threshold: [max_abs.unwrap_or(f64::INFINITY); 4],
        failing: FailBudget::Fraction(fail_fraction.unwrap_or(0.0)),
        rmse: None,
        alpha: a.has_alpha && b.has_alpha,
    };
    let comparison = dvr::testing::compare(&a.image, &b.image, &bounds).map_err(|e| {
        dvr::Error::invalid(format!(
            "{} and {}: {e}",
            actual.display(),
            expected.display()
        ))
    })?;
    if let Some(output) = diff_output {
        let scale = match max_abs {
            Some(m) if m > 0.0 && m.is_finite() => 1.0 / m,
            _ if comparison.max_abs > 0.0 && comparison.max_abs.is_finite() => {
                1.0 / comparison.max_abs
            }
            _ => 1.0,
        };
        let png = difference_image(&a.image, &b.image, scale)?
            .encode_png(PngAlpha::Opaque)
            .map_err(dvr::Error::invalid)?;
        output.commit(&[png])?;
    }
    write_stdout(&format!("{}\n", comparison.summary()))?;
    let too_many = comparison.failing > bounds.failing.allowed(comparison.pixels);
    let too_far = rmse.is_some_and(|limit| comparison.rmse > limit);
    Ok(if too_many || too_far {
        Outcome::BoundExceeded
    } else {
        Outcome::Done
    })
}

fn run(command: Command) -> Result<Outcome> {
    let done = |()| Outcome::Done;
    match command {
        Command::Render {
            scene,
            output,
            flags,
        } => {
            let mut loaded = Scene::load(&scene)?;
            // Errors name the scene file unless they already name a file of their own.
            let name_scene = |e: dvr::Error| match e {
                dvr::Error::File { .. } | dvr::Error::Output { .. } => e,
                other => dvr::Error::file(&scene, other),
            };
            loaded.apply(&flags.overrides()).map_err(name_scene)?;
            render_to_files(&loaded, Some(&scene), &output, &flags)
                .map_err(name_scene)
                .map(done)
        }
        Command::Demo { output, flags } => {
            let mut scene = Scene::demo()?;
            scene.apply(&flags.overrides())?;
            render_to_files(&scene, None, &output, &flags).map(done)
        }
        Command::Info { file } => info(&file).map(done),
        #[cfg(feature = "viewer")]
        Command::View {
            scene,
            width,
            height,
            present,
            frames_in_flight,
            screenshot,
            frames,
            resize_at,
            stats,
        } => viewer::run(viewer::ViewOptions {
            frames: frames.or(screenshot.as_ref().map(|_| 1)),
            scene,
            width,
            height,
            present,
            frames_in_flight,
            screenshot,
            resize_at,
            stats,
        })
        .map(done),
        Command::Compare {
            actual,
            expected,
            max_abs,
            rmse,
            fail_fraction,
            diff,
        } => compare(
            &actual,
            &expected,
            (max_abs, rmse, fail_fraction),
            diff.as_deref(),
        ),
        Command::Bench { args } => {
            write_stdout(&bench::bench_command(&args)?)?;
            Ok(Outcome::Done)
        }
        Command::Sweep { args } => {
            write_stdout(&bench::sweep_command(&args)?)?;
            Ok(Outcome::Done)
        }
    }
}

/// Renders `scene` (read from `scene_path`) to the PNG `png` and the EXR of `--exr`. Every
/// output is checked, and its temporary file made, before the volume is read; both are
/// encoded before either is written, and each is written whole or not at all.
fn render_to_files(
    scene: &Scene,
    scene_path: Option<&Path>,
    png: &Path,
    flags: &RenderFlags,
) -> Result<()> {
    for warning in scene
        .warnings
        .iter()
        .chain(&dvr::headless::unused_settings(scene))
    {
        eprintln!("dvr: warning: {warning}");
    }
    let probe = scene.probe_volume()?;
    let inputs = Scene::input_files(scene_path, &probe);
    let mut requests = vec![(png, FileFormat::Png)];
    if let Some(exr) = &flags.exr {
        requests.push((exr.as_path(), FileFormat::Exr));
    }
    if let Some(report) = &flags.report {
        requests.push((report.as_path(), FileFormat::Json));
    }
    let outputs = Outputs::prepare(&requests, &inputs)?;
    let ctx = if scene.render.method.row().runs_on_gpu() {
        Some(Context::new(&ContextDesc::from_env()?)?)
    } else {
        None
    };
    let (volume, warnings) = dvr::headless::load_probed_volume(scene, ctx.as_ref(), &probe)?;
    for warning in &warnings {
        eprintln!("dvr: warning: {warning}");
    }
    let mut scene = scene.clone();
    let choice = tolerance::choose_for_tolerance(ctx.as_ref(), &mut scene, &volume)?;
    let scene = &scene;
    let started = std::time::Instant::now();
    let rendered = render_scene(ctx.as_ref(), scene, &volume)?;
    for warning in &rendered.warnings {
        eprintln!("dvr: warning: {warning}");
    }
    let wall_ms = started.elapsed().as_secs_f64() * 1e3;
    let alpha = if flags.png_alpha {
        PngAlpha::Coverage
    } else {
        PngAlpha::Opaque
    };
    let encoding_error = |path: &Path| {
        let path = path.to_path_buf();
        move |message| dvr::Error::Output { path, message }
    };
    let mut contents = vec![rendered
        .image
        .encode_png(alpha)
        .map_err(encoding_error(png))?];
    if let Some(exr) = &flags.exr {
        contents.push(rendered.image.encode_exr().map_err(encoding_error(exr))?);
    }
    if flags.report.is_some() {
        contents.push(
            format!(
                "{}\n",
                report_json(scene, &rendered, choice.as_ref(), volume.half_extent())
            )
            .into_bytes(),
        );
    }
    let destination = outputs.files()[0].describe();
    outputs.commit(&contents)?;
    report(scene, &rendered, ctx.as_ref(), wall_ms, &destination);
    Ok(())
}

/// `--report`: what was rendered, with which settings, and what a tolerance chose.
fn report_json(
    scene: &Scene,
    rendered: &Rendered,
    choice: Option<&ToleranceChoice>,
    half: glam::DVec3,
) -> serde_json::Value {
    let r = &scene.render;
    let resources = rendered.resources.as_ref().map(ResourceReport::to_json);
    let field = |key: &str| resources.as_ref().map(|r| r[key].clone());
    serde_json::json!({
        "method": rendered.method.name(),
        "width": scene.camera.width,
        "height": scene.camera.height,
        "compositing": r.compositing.name(),
        "framebuffer": r.framebuffer.name(),
        "step": r.sampling.step(half),
        "slices": rendered.slices,
        "early_termination": r.early_termination,
        "empty_space_skipping": r.empty_space_skipping,
        "gpu_ms": rendered.gpu_ms,
        "bricks": scene.bricks,
        "brick_size": scene.brick_size.voxels(),
        "lod": r.lod,
        "passes": rendered.bricks.map(|b| serde_json::json!({
            "passes": b.passes,
            "bricks_loaded": b.loaded,
            "bricks": b.bricks,
            "pool_slots": b.slots,
        })),
        "tolerance": choice,
        "resources": field("resources"),
        "pipelines": field("pipelines"),
        "total_bytes": field("total_bytes"),
    })
}

fn report(
    scene: &Scene,
    rendered: &Rendered,
    ctx: Option<&Context>,
    wall_ms: f64,
    destination: &str,
) {
    let device = ctx.map_or_else(|| "CPU".to_string(), Context::device_name);
    let mut line = format!(
        "dvr: {} {}x{} {} {} on {device}",
        rendered.method,
        scene.camera.width,
        scene.camera.height,
        scene.render.compositing.name(),
        scene.render.framebuffer.name(),
    );
    if let Some(slices) = rendered.slices {
        line.push_str(&format!(", {slices} slices"));
    }
    if let Some(gpu_ms) = rendered.gpu_ms {
        line.push_str(&format!(", GPU {gpu_ms:.2} ms"));
    }
    if let Some(b) = rendered.bricks {
        line.push_str(&format!(
            ", {} passes over {} of {} bricks in a pool of {}",
            b.passes, b.loaded, b.bricks, b.slots
        ));
    }
    line.push_str(&format!(", total {wall_ms:.0} ms -> {destination}"));
    eprintln!("{line}");
}

fn info(file: &Path) -> Result<()> {
    use std::fmt::Write as _;
    let loaded = dvr::volume::load(file)?;
    for warning in &loaded.warnings {
        eprintln!("dvr: warning: {warning}");
    }
    let volume = &loaded.volume;
    let [nx, ny, nz] = volume.dims();
    let [lo, hi] = volume.value_range();
    let data = volume.data();
    let encoding = TexelEncoding::of(data);
    let gpu_bytes = u64::from(nx) * u64::from(ny) * u64::from(nz) * encoding.bytes;
    let mut stored = format!("file: {}", loaded.file_type);
    if let Some((slope, inter)) = loaded.scaling {
        stored.push_str(&format!(
            ", scaled by {} and offset by {}",
            Short(slope),
            Short(inter)
        ));
    }
    // Written to a string first and printed at once: `dvr info x | head` must not panic on
    // the closed pipe.
    let mut out = String::new();
    let _ = writeln!(out, "file     {}", file.display());
    let _ = writeln!(out, "format   {}", loaded.format);
    let _ = writeln!(out, "dims     {nx} x {ny} x {nz}");
    let _ = writeln!(out, "spacing  {:?}", volume.spacing());
    let _ = writeln!(out, "type     {} ({stored})", data.type_name());
    let _ = writeln!(out, "range    [{}, {}]", Short(lo), Short(hi));
    let mib = |bytes: u64| bytes as f64 / (1 << 20) as f64;
    let voxels = u64::from(nx) * u64::from(ny) * u64::from(nz);
    let _ = writeln!(
        out,
        "gpu      {:.1} MiB ({:?})",
        mib(gpu_bytes),
        encoding.format
    );
    // What the optional derived volumes add (docs/MODEL.md §3, §5).
    let classified = dvr::model::ClassifiedFormat::ALL
        .map(|f| format!("{} {:.1} MiB", f.name(), mib(voxels * f.bytes())))
        .join(", ");
    let _ = writeln!(out, "         + classified (pre): {classified}");
    let _ = writeln!(
        out,
        "         + precomputed gradients: {:.1} MiB",
        mib(voxels * 8)
    );
    let _ = writeln!(
        out,
        "         + slice2d stacks: {:.1} MiB (three copies; under pre, of the classified volume: {})",
        mib(3 * gpu_bytes),
        dvr::model::ClassifiedFormat::ALL
            .map(|f| format!("{} {:.1} MiB", f.name(), mib(3 * voxels * f.bytes())))
            .join(", ")
    );
    let _ = writeln!(
        out,
        "         + pre-integration table: {:.1} MiB",
        mib(dvr::transfer::preintegrated::TABLE_BYTES)
    );
    const BINS: usize = 16;
    let mut bins = [0u64; BINS];
    for i in 0..data.len() {
        let s = volume.scalar_at(i);
        bins[((s * BINS as f64) as usize).min(BINS - 1)] += 1;
    }
    let peak = bins.iter().copied().max().unwrap_or(1).max(1);
    let [wlo, whi] = volume.window();
    let _ = writeln!(
        out,
        "histogram (window [{}, {}], {BINS} bins)",
        Short(wlo),
        Short(whi)
    );
    for (i, count) in bins.iter().enumerate() {
        let bar = "#".repeat((count * 40 / peak) as usize);
        let from = wlo + (whi - wlo) * i as f64 / BINS as f64;
        let from = Short(from).to_string();
        let _ = writeln!(out, "  {from:>12} {count:>10} {bar}");
    }
    use std::io::Write as _;
    match std::io::stdout().lock().write_all(out.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => {
            Err(dvr::Error::invalid(format!("cannot write to stdout: {e}")))
        }
        _ => Ok(()),
    }
}

//! Experiments: GPU timing of any method, the fill-rate and blending roofline, parameter
//! sweeps of speed against accuracy, and the course's table. Method-agnostic: everything
//! drives a [`dvr::headless::scene_renderer::SceneRenderer`], so every method it renders is
//! measured the same way.
//!
//! - [`harness`]: `dvr bench SCENE.toml` (frames, warm-up, orbit; GPU time from timestamps,
//!   fragments from a pipeline-statistics query, CPU recording time, wall time);
//! - [`fill_rate`]: `dvr bench --fill-rate`, full-screen quads per blend state and format,
//!   and slicing's efficiency against it;
//! - [`sweep`]: `dvr sweep SCENE.toml --vary KEY=V1,V2 --out DIR`, with the error against
//!   the CPU reference, CSV, JSON and [`plots`];
//! - [`table`]: `dvr bench --table`, the course's fps table;
//! - [`memory`]: resident memory and the allocator's usage over the measured frames;
//! - [`stats`]: min/median/max summaries and image errors.
//!
//! No timing is asserted anywhere: numbers depend on the machine.

pub mod fill_rate;
pub mod harness;
pub mod memory;
pub mod plots;
pub mod stats;
pub mod sweep;
pub mod table;
#[cfg(test)]
mod tests;

use std::path::{Path, PathBuf};

use clap::Args;
use dvr::error::{Error, Result};
use dvr::output::file::{FileFormat, Outputs};
use dvr::scene::{Overrides, Scene, OVERRIDE_KEYS};
use dvr::target::TargetFormat;
use dvr::vulkan::{Context, ContextDesc};

use crate::flags::RenderFlags;
use crate::tolerance::choose_for_tolerance;
use fill_rate::{format_results, run_fill_rate, FillRateOptions};

// Progress and warnings on stderr never panic: a closed or full stderr drops the line.
macro_rules! eprintln {
    ($($arg:tt)*) => { stderr_line(format_args!($($arg)*)) };
}

fn stderr_line(line: std::fmt::Arguments) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr(), "{line}");
}
use harness::{bench_scene, BenchOptions};
use sweep::{run_sweep, Axis, SweepOptions};
use table::{format_table, run_table, table_json, TableOptions};

/// What `dvr bench` was asked for.
#[derive(Args)]
pub struct BenchArgs {
    /// The scene (TOML); none with --fill-rate or --table.
    pub scene: Option<PathBuf>,
    /// Measure the fill-rate and blending roofline instead of a scene.
    #[arg(long)]
    pub fill_rate: bool,
    /// Reproduce the course's table: slicing, RC, RC-α, RC-β on four data sets.
    #[arg(long)]
    pub table: bool,
    /// Measured frames.
    #[arg(long)]
    pub frames: Option<u32>,
    /// Unmeasured frames before them.
    #[arg(long)]
    pub warmup: Option<u32>,
    /// Degrees the camera orbits per frame.
    #[arg(long, allow_negative_numbers = true)]
    pub orbit: Option<f64>,
    /// Full-screen quads per roofline frame (--fill-rate).
    #[arg(long)]
    pub layers: Option<u32>,
    /// End stdout with one JSON object on one line.
    #[arg(long)]
    pub json: bool,
    // `dvr render`'s flags (`--exr` writes the last frame).
    #[command(flatten)]
    pub flags: RenderFlags,
}

/// What `dvr sweep` was asked for.
#[derive(Args)]
pub struct SweepArgs {
    /// The scene (TOML).
    pub scene: PathBuf,
    /// KEY=V1,V2,... (step, slices, method, framebuffer, compositing, ...); repeatable.
    #[arg(long)]
    pub vary: Vec<String>,
    /// A named set of --vary axes, before any given: `accumulation` (slices 2 to 8192 on
    /// rgba8, rgba16f and rgba32f, under and over; docs/ACCURACY.md).
    #[arg(long)]
    pub preset: Option<String>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Measured frames per combination.
    #[arg(long)]
    pub frames: Option<u32>,
    /// Unmeasured frames before them.
    #[arg(long)]
    pub warmup: Option<u32>,
    // `dvr render`'s flags.
    #[command(flatten)]
    pub flags: RenderFlags,
}

fn context() -> Result<Context> {
    Context::new(&ContextDesc::from_env()?)
}

/// Errors name the scene file unless they already name a file of their own.
fn naming(scene: &Path) -> impl Fn(Error) -> Error + '_ {
    move |e| match e {
        Error::File { .. } | Error::Output { .. } => e,
        other => Error::file(scene, other),
    }
}

fn load_scene(path: &Path, overrides: &Overrides) -> Result<Scene> {
    let mut scene = Scene::load(path)?;
    scene.apply(overrides).map_err(naming(path))?;
    for warning in scene
        .warnings
        .iter()
        .chain(&dvr::headless::unused_settings(&scene))
    {
        eprintln!("dvr: warning: {warning}");
    }
    Ok(scene)
}

fn json_line(value: &serde_json::Value) -> String {
    format!("{value}\n")
}

/// Runs `dvr bench`; returns what goes to stdout.
pub fn bench_command(args: &BenchArgs) -> Result<String> {
    match (args.fill_rate, args.table, &args.scene) {
        (true, true, _) => Err(Error::invalid(
            "--fill-rate and --table are separate benches: give one",
        )),
        (true, false, None) => fill_rate_command(args),
        (false, true, None) => table_command(args),
        (true, _, Some(_)) | (_, true, Some(_)) => {
            Err(Error::invalid("--fill-rate and --table take no scene file"))
        }
        (false, false, Some(scene)) => scene_command(scene, args),
        (false, false, None) => Err(Error::invalid(
            "dvr bench needs a scene file, --fill-rate or --table",
        )),
    }
}

fn scene_command(path: &Path, args: &BenchArgs) -> Result<String> {
    let overrides = args.flags.overrides();
    if args.layers.is_some() {
        return Err(Error::invalid("--layers belongs to --fill-rate"));
    }
    let mut scene = load_scene(path, &overrides)?;
    let name = naming(path);
    if !scene.render.method.row().runs_on_gpu() {
        return Err(name(Error::invalid(
            "dvr bench times GPU methods; the reference renders on the CPU",
        )));
    }
    let defaults = BenchOptions::default();
    let options = BenchOptions {
        frames: args.frames.unwrap_or(defaults.frames),
        warmup: args.warmup.unwrap_or(defaults.warmup),
        orbit_deg: args.orbit.unwrap_or(0.0),
    };
    options.validate()?;
    // The EXR's destination is checked (and its temporary file made) before any work.
    let probe = scene.probe_volume()?;
    let inputs = Scene::input_files(Some(path), &probe);
    let exr = args
        .flags
        .exr
        .as_deref()
        .map(|exr| Outputs::prepare(&[(exr, FileFormat::Exr)], &inputs))
        .transpose()?;
    let ctx = context()?;
    let (volume, _) = dvr::headless::load_probed_volume(&scene, Some(&ctx), &probe)?;
    choose_for_tolerance(Some(&ctx), &mut scene, &volume).map_err(&name)?;
    let (bench, image) = bench_scene(&ctx, &scene, &volume, &options).map_err(&name)?;
    if let Some(exr) = exr {
        let bytes = image.encode_exr().map_err(Error::invalid)?;
        exr.commit(&[bytes])?;
    }
    let mut out = bench.summary_text();
    if args.json {
        out.push_str(&json_line(&bench.to_json()));
    }
    Ok(out)
}

fn reject_scene_flags(o: &Overrides, what: &str) -> Result<()> {
    match OVERRIDE_KEYS
        .iter()
        .find(|key| key.scene_only && (key.given)(o))
    {
        Some(key) => Err(Error::invalid(format!(
            "{} does not apply to {what}",
            key.flag
        ))),
        None => Ok(()),
    }
}

fn fill_rate_command(args: &BenchArgs) -> Result<String> {
    let overrides = args.flags.overrides();
    reject_scene_flags(&overrides, "--fill-rate")?;
    if args.orbit.is_some() || args.flags.exr.is_some() {
        return Err(Error::invalid(
            "--orbit and --exr do not apply to --fill-rate",
        ));
    }
    let defaults = FillRateOptions::default();
    let formats = match &overrides.framebuffer {
        Some(name) => vec![name.parse::<TargetFormat>()?],
        None => defaults.formats.clone(),
    };
    let options = FillRateOptions {
        width: overrides.width.unwrap_or(defaults.width),
        height: overrides.height.unwrap_or(defaults.height),
        layers: args.layers.unwrap_or(defaults.layers),
        formats,
        frames: args.frames.unwrap_or(defaults.frames),
        warmup: args.warmup.unwrap_or(defaults.warmup),
        ..defaults
    };
    let ctx = context()?;
    let results = run_fill_rate(&ctx, &options, |r| {
        eprintln!(
            "dvr: fill rate {} {} {}: {:.1} M fragments/s",
            r.framebuffer,
            r.shader.name(),
            r.blend.name(),
            r.fragments_per_s * 1e-6
        );
    })?;
    let mut out = format!(
        "fill-rate roofline on {}: {}x{}, {} layers, {} frames after {} warm-up\n",
        ctx.device_name(),
        options.width,
        options.height,
        options.layers,
        options.frames,
        options.warmup
    );
    out.push_str(&format_results(&results));
    if args.json {
        out.push_str(&json_line(&serde_json::json!({
            "device": ctx.device_name(),
            "width": options.width,
            "height": options.height,
            "layers": options.layers,
            "results": results,
        })));
    }
    Ok(out)
}

fn table_command(args: &BenchArgs) -> Result<String> {
    let overrides = args.flags.overrides();
    reject_scene_flags(&overrides, "--table")?;
    if overrides.framebuffer.is_some() || args.orbit.is_some() || args.layers.is_some() {
        return Err(Error::invalid(
            "--table takes --width, --height, --frames, --warmup and --json",
        ));
    }
    let defaults = TableOptions::default();
    let options = TableOptions {
        width: overrides.width.unwrap_or(defaults.width),
        height: overrides.height.unwrap_or(defaults.height),
        bench: BenchOptions {
            frames: args.frames.unwrap_or(defaults.bench.frames),
            warmup: args.warmup.unwrap_or(defaults.bench.warmup),
            orbit_deg: 0.0,
        },
        ..defaults
    };
    if !options.colin27.is_file() {
        eprintln!(
            "dvr: note: Colin27 is not installed at {} (apt-get install mricron-data); \
             the table has the synthetic data sets only",
            options.colin27.display()
        );
    }
    let ctx = context()?;
    let cells = run_table(&ctx, &options, |c| {
        eprintln!(
            "dvr: table {} {}: {:.2} fps (GPU median {:.1} ms)",
            c.dataset, c.preset, c.fps, c.gpu_ms.median
        );
    })?;
    let mut out = format!(
        "fps (1000 / median GPU ms) at {}x{} on {}, {} frames after {} warm-up\n",
        options.width,
        options.height,
        ctx.device_name(),
        options.bench.frames,
        options.bench.warmup
    );
    out.push_str(&format_table(&cells));
    if args.json {
        out.push_str(&json_line(&table_json(
            &cells,
            &ctx.device_name(),
            &options,
        )));
    }
    Ok(out)
}

/// The `--vary` axes of `dvr sweep --preset NAME`: `accumulation`, the precision of
/// accumulating many slices (docs/ACCURACY.md, "Accumulation precision"): 2 to 8192 slices
/// in powers of two, each framebuffer format, front to back and back to front.
pub fn sweep_preset(name: &str) -> Result<Vec<String>> {
    match name {
        "accumulation" => {
            let slices: Vec<String> = (1..=13).map(|p| (1u32 << p).to_string()).collect();
            Ok(vec![
                format!("slices={}", slices.join(",")),
                "framebuffer=rgba8,rgba16f,rgba32f".to_owned(),
                "compositing=under,over".to_owned(),
            ])
        }
        other => Err(Error::invalid(format!(
            "--preset {other:?}: the presets are: accumulation"
        ))),
    }
}

/// Runs `dvr sweep`; returns what goes to stdout.
pub fn sweep_command(args: &SweepArgs) -> Result<String> {
    let mut vary = match &args.preset {
        Some(name) => sweep_preset(name)?,
        None => Vec::new(),
    };
    vary.extend_from_slice(&args.vary);
    let overrides = args.flags.overrides();
    let axes = Axis::parse_all(&vary)?;
    sweep::check_flags_against_axes(&axes, &overrides)?;
    let scene = load_scene(&args.scene, &overrides)?;
    let name = naming(&args.scene);
    let options = SweepOptions {
        axes,
        out_dir: args.out.clone(),
        bench: BenchOptions {
            frames: args.frames.unwrap_or(3),
            warmup: args.warmup.unwrap_or(1),
            orbit_deg: 0.0,
        },
        progress: true,
    };
    options.bench.validate()?;
    let ctx = context()?;
    let (volume, _) = dvr::headless::load_volume_for(&scene, Some(&ctx))?;
    let result = run_sweep(&ctx, &scene, &volume, &options).map_err(&name)?;
    let mut out =
        String::from("  #  label            gpu ms    rmse        max       psnr dB   samples\n");
    for row in &result.rows {
        match &row.failure {
            Some(failure) => out.push_str(&format!(
                "{:>3}  {:<16} failed: {failure}\n",
                row.index, row.label
            )),
            None => out.push_str(&format!(
                "{:>3}  {:<16} {:>8.2}  {:>10.3e} {:>10.3e} {:>7.2}   {}\n",
                row.index,
                row.label,
                row.gpu_ms.median,
                row.error.rmse,
                row.error.max_abs,
                row.error.psnr_db,
                row.samples
                    .map_or_else(|| "n/a".to_string(), |s| s.to_string())
            )),
        }
    }
    out.push_str(&format!(
        "wrote {}, {}",
        result.csv.display(),
        result.json.display()
    ));
    for plot in &result.plots {
        out.push_str(&format!(", {}", plot.display()));
    }
    out.push('\n');
    Ok(out)
}

//! Parameter sweeps: every combination of the `--vary` axes renders the scene, is timed like a
//! bench, and is compared with the CPU reference (RMSE, maximum, PSNR over RGB).
//!
//! The result set, `DIR/results.csv`, `DIR/results.json` and the two plots, is written at the
//! end, each file to a temporary file first, and renamed into place only once all of them are
//! written: `DIR` holds all of the new set or all of the old one. While the sweep runs, each
//! row is also appended (and flushed) to `DIR/results.partial.csv`, so an interrupted sweep
//! keeps what it measured; a finished one removes it. A sweep holds a lock on `DIR`
//! (`DIR/.dvr-sweep.lock`, an `flock` the system releases when the process ends, with its
//! pid inside): a second sweep into the same directory is refused, naming the first's pid.

use std::collections::HashMap;
use std::fs::File;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Map, Value};

use super::harness::{bench_frames, summarise, BenchOptions};
use super::plots;
pub use super::stats::SweepRow;
use super::stats::{finite, ImageError, Summary};
use super::table::preset_overrides;
use dvr::error::{Error, Result};
use dvr::headless::render_scene;
use dvr::headless::scene_renderer::SceneRenderer;
use dvr::model::Sampling;
use dvr::output::file::{FileFormat, Outputs};
use dvr::output::FloatImage;
use dvr::scene::{override_key, Overrides, Scene, OVERRIDE_KEYS};
use dvr::volume::Volume;
use dvr::vulkan::Context;

/// One `--vary KEY=V1,V2,...`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Axis {
    pub key: String,
    pub values: Vec<String>,
}

impl Axis {
    /// Parses `KEY=V1,V2,...`.
    pub fn parse(spec: &str) -> Result<Self> {
        let (key, values) = spec.split_once('=').ok_or_else(|| {
            Error::invalid(format!("--vary {spec:?}: expected KEY=VALUE[,VALUE...]"))
        })?;
        let key = key.trim().replace('-', "_");
        if override_key(&key).is_none() {
            return Err(Error::invalid(format!(
                "--vary: unknown key {key:?} (expected one of: {})",
                OVERRIDE_KEYS.map(|k| k.name).join(", ")
            )));
        }
        let values: Vec<String> = values
            .split(',')
            .map(|v| v.trim().to_string())
            .filter(|v| !v.is_empty())
            .collect();
        if values.is_empty() {
            return Err(Error::invalid(format!("--vary {key}: no values")));
        }
        // One value twice (as text, or as the same number) would measure one setting twice.
        let same = |a: &str, b: &str| {
            a == b || matches!((a.parse::<f64>(), b.parse::<f64>()), (Ok(x), Ok(y)) if x == y)
        };
        for (i, value) in values.iter().enumerate() {
            if let Some(earlier) = values[..i].iter().find(|v| same(v, value)) {
                return Err(Error::invalid(format!(
                    "--vary {key}: {value} is given twice (as {earlier} before it)"
                )));
            }
        }
        Ok(Self { key, values })
    }

    /// Parses every `--vary`; a key given twice is an error (its columns would disagree).
    pub fn parse_all<S: AsRef<str>>(specs: &[S]) -> Result<Vec<Self>> {
        let mut axes: Vec<Self> = Vec::with_capacity(specs.len());
        for spec in specs {
            let axis = Self::parse(spec.as_ref())?;
            if axes.iter().any(|a| a.key == axis.key) {
                return Err(Error::invalid(format!(
                    "--vary {}: given twice (list every value in one --vary {}=A,B,...)",
                    axis.key, axis.key
                )));
            }
            axes.push(axis);
        }
        Ok(axes)
    }
}

/// Refuses a flag that an axis also sets (`--step` with `--vary step=...`, or with `--vary
/// slices=...`, which sets the same sampling; a key a `method` preset sets): each
/// combination's value would replace it in silence.
pub fn check_flags_against_axes(axes: &[Axis], flags: &Overrides) -> Result<()> {
    let sampling = |o: &Overrides| o.step.is_some() || o.slices.is_some();
    for axis in axes {
        for value in &axis.values {
            let varied = overrides_for(&[(axis.key.clone(), value.clone())])?;
            let clash = OVERRIDE_KEYS.iter().find(|key| {
                let sets_sampling = matches!(key.name, "step" | "slices");
                (key.given)(flags) && ((key.given)(&varied) || (sets_sampling && sampling(&varied)))
            });
            if let Some(key) = clash {
                return Err(Error::invalid(format!(
                    "{} is also set by --vary {}={value}, whose value would replace it: give its values in --vary only",
                    key.flag, axis.key
                )));
            }
        }
    }
    Ok(())
}

/// Every combination of `axes`, the first axis varying slowest; one empty combination when
/// there are no axes.
pub fn combinations(axes: &[Axis]) -> Vec<Vec<(String, String)>> {
    axes.iter().fold(vec![Vec::new()], |combos, axis| {
        combos
            .iter()
            .flat_map(|combo| {
                axis.values.iter().map(move |value| {
                    let mut next = combo.clone();
                    next.push((axis.key.clone(), value.clone()));
                    next
                })
            })
            .collect()
    })
}

/// The overrides of one combination. A `method` value may be a method name or a preset of the
/// course's table (`slicing`, `rc`, `rc-alpha`, `rc-beta`); explicit keys win over a preset.
pub fn overrides_for(combo: &[(String, String)]) -> Result<Overrides> {
    let mut o = Overrides::default();
    if let Some((_, method)) = combo.iter().find(|(k, _)| k == "method") {
        o = preset_overrides(method).unwrap_or(Overrides {
            method: Some(method.clone()),
            ..Overrides::default()
        });
    }
    for (key, value) in combo.iter().filter(|(k, _)| k != "method") {
        let entry = override_key(key)
            .ok_or_else(|| Error::invalid(format!("--vary: unknown key {key:?}")))?;
        (entry.set)(&mut o, value).map_err(|e| Error::invalid(format!("--vary {e}")))?;
    }
    Ok(o)
}

/// What a sweep does.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepOptions {
    pub axes: Vec<Axis>,
    pub out_dir: PathBuf,
    /// Frames per combination (the median is reported).
    pub bench: BenchOptions,
    /// Draw a progress bar on stderr (it hides itself where stderr is not a terminal).
    pub progress: bool,
}

impl SweepRow {
    fn to_json(&self) -> Value {
        let params: Map<String, Value> = self
            .params
            .iter()
            .map(|(k, v)| (k.clone(), Value::String(v.clone())))
            .collect();
        json!({
            "index": self.index,
            "params": params,
            "label": self.label,
            "method": self.method,
            "framebuffer": self.framebuffer,
            "step": self.step,
            "slices": self.slices,
            "samples": self.samples,
            "fragments": self.fragments,
            "gpu_ms_min": self.gpu_ms.min,
            "gpu_ms_median": self.gpu_ms.median,
            "gpu_ms_max": self.gpu_ms.max,
            "wall_ms_median": self.wall_ms_median,
            "rmse": finite(self.error.rmse),
            "max_abs": finite(self.error.max_abs),
            "psnr_db": finite(self.error.psnr_db),
            "failure": self.failure,
        })
    }
}

/// What a sweep wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct SweepResult {
    pub rows: Vec<SweepRow>,
    pub csv: PathBuf,
    pub json: PathBuf,
    pub plots: Vec<PathBuf>,
}

const CSV_FIXED: [&str; 14] = [
    "label",
    "method",
    "framebuffer",
    "step",
    "slices",
    "samples",
    "fragments",
    "gpu_ms_min",
    "gpu_ms_median",
    "gpu_ms_max",
    "wall_ms_median",
    "rmse",
    "max_abs",
    "psnr_db",
];

/// A CSV field, quoted where it needs to be.
fn csv_field(text: &str) -> String {
    if text.contains([',', '"', '\n']) {
        format!("\"{}\"", text.replace('"', "\"\""))
    } else {
        text.to_string()
    }
}

fn opt<T: ToString>(value: Option<T>) -> String {
    value.map_or_else(String::new, |v| v.to_string())
}

fn csv_line(row: &SweepRow) -> String {
    let failed = row.failure.is_some();
    let number = |v: f64| if failed { String::new() } else { v.to_string() };
    let mut fields = vec![row.index.to_string()];
    fields.extend(row.params.iter().map(|(_, v)| v.clone()));
    fields.extend([
        row.label.clone(),
        row.method.clone(),
        row.framebuffer.clone(),
        opt(row.step),
        opt(row.slices),
        opt(row.samples),
        opt(row.fragments),
        number(row.gpu_ms.min),
        number(row.gpu_ms.median),
        number(row.gpu_ms.max),
        number(row.wall_ms_median),
        number(row.error.rmse),
        number(row.error.max_abs),
        number(row.error.psnr_db),
        row.failure.clone().unwrap_or_default(),
    ]);
    let fields: Vec<String> = fields.iter().map(|f| csv_field(f)).collect();
    fields.join(",") + "\n"
}

fn io_error(path: &Path, e: std::io::Error) -> Error {
    Error::Output {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The reference of a combination: the CPU reference at a quarter voxel of the longest axis,
/// whatever the combination's step, cached by what it depends on (camera, compositing,
/// background).
fn reference_scene(scene: &Scene, volume: &Volume) -> Scene {
    let quarter_voxel = 0.25 / f64::from(volume.dims().into_iter().max().unwrap_or(1));
    let mut reference = scene.clone();
    reference.render.method = dvr::model::Method::Reference;
    reference.render.sampling = Sampling::Step(quarter_voxel);
    reference
}

fn measure(
    ctx: &Context,
    scene: &Scene,
    volume: &Volume,
    bench: &BenchOptions,
    reference: &FloatImage,
) -> Result<(super::harness::SceneBench, ImageError)> {
    let mut renderer = SceneRenderer::new(ctx, scene, volume)?;
    let frames = bench_frames(&mut renderer, bench)?;
    let image = renderer.read_image()?;
    let summary = summarise(ctx, &renderer, bench, frames);
    Ok((summary, ImageError::between(&image, reference)?))
}

/// Runs the sweep of `base` (whose volume is `volume`). Every combination is checked before
/// anything renders; one that fails to render is recorded with its failure and the sweep goes
/// on.
pub fn run_sweep(
    ctx: &Context,
    base: &Scene,
    volume: &Volume,
    options: &SweepOptions,
) -> Result<SweepResult> {
    options.bench.validate()?;
    if options.bench.orbit_deg != 0.0 {
        return Err(Error::invalid(
            "a sweep compares each frame with the reference: --orbit is not allowed",
        ));
    }
    let combos = combinations(&options.axes);
    let mut scenes = Vec::with_capacity(combos.len());
    for combo in &combos {
        let mut scene = base.clone();
        scene
            .apply(&overrides_for(combo)?)
            .map_err(|e| Error::invalid(format!("{}: {e}", describe(combo))))?;
        if !scene.render.method.row().runs_on_gpu() {
            return Err(Error::invalid(
                "a sweep measures GPU methods against the reference; the reference is not one",
            ));
        }
        crate::tolerance::choose_for_tolerance(Some(ctx), &mut scene, volume)?;
        scenes.push(scene);
    }
    let dir = &options.out_dir;
    if std::fs::metadata(dir).is_ok_and(|meta| !meta.is_dir()) {
        return Err(Error::Output {
            path: dir.clone(),
            message: "--out exists and is not a directory; give a directory for the results".into(),
        });
    }
    std::fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
    let _lock = SweepLock::acquire(dir)?;
    let csv_path = dir.join("results.csv");
    let json_path = dir.join("results.json");
    let plot_paths = [
        dir.join("error_vs_time.png"),
        dir.join("time_vs_samples.png"),
    ];
    // Checked, with their temporary files made, before anything renders.
    let outputs = Outputs::prepare(
        &[
            (csv_path.as_path(), FileFormat::Csv),
            (json_path.as_path(), FileFormat::Json),
            (plot_paths[0].as_path(), FileFormat::Png),
            (plot_paths[1].as_path(), FileFormat::Png),
        ],
        &[] as &[&Path],
    )?;
    let header = csv_header(&options.axes);
    let partial_path = dir.join(PARTIAL_CSV);
    let mut partial = create_replacing(&partial_path).map_err(|e| io_error(&partial_path, e))?;
    partial
        .write_all(header.as_bytes())
        .map_err(|e| io_error(&partial_path, e))?;

    let bar = if options.progress {
        ProgressBar::new(combos.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    if let Ok(style) =
        ProgressStyle::with_template("{bar:30} {pos}/{len} [{elapsed} < {eta}] {msg}")
    {
        bar.set_style(style);
    }
    let device = ctx.device_name();
    let method_varied = options.axes.iter().any(|a| a.key == "method");
    let mut references: HashMap<String, FloatImage> = HashMap::new();
    let mut rows = Vec::with_capacity(combos.len());
    for (index, (combo, scene)) in combos.iter().zip(&scenes).enumerate() {
        bar.set_message(describe(combo));
        let label = if method_varied {
            combo
                .iter()
                .find(|(k, _)| k == "method")
                .map_or_else(|| scene.render.method.to_string(), |(_, v)| v.clone())
        } else {
            scene.render.method.to_string()
        };
        let reference_scene = reference_scene(scene, volume);
        let key = format!(
            "{:?}",
            (
                reference_scene.camera,
                reference_scene.render.compositing,
                reference_scene.render.background
            )
        );
        if !references.contains_key(&key) {
            let image = render_scene(None, &reference_scene, volume)?.image;
            references.insert(key.clone(), image);
        }
        let reference = references
            .get(&key)
            .ok_or_else(|| Error::invalid("the reference cache lost an image"))?;
        let mut row = SweepRow {
            index,
            params: combo.clone(),
            label,
            method: scene.render.method.to_string(),
            framebuffer: scene.render.framebuffer.name().to_string(),
            step: match scene.render.sampling {
                Sampling::Step(step) => Some(step),
                Sampling::Slices(_) => None,
            },
            slices: None,
            samples: None,
            fragments: None,
            gpu_ms: Summary::default(),
            wall_ms_median: 0.0,
            error: ImageError::default(),
            failure: None,
        };
        match measure(ctx, scene, volume, &options.bench, reference) {
            Ok((bench, error)) => {
                row.method = bench.method.clone();
                row.slices = bench.slices;
                row.samples = bench.samples;
                row.fragments = bench.fragments;
                row.gpu_ms = bench.gpu_ms;
                row.wall_ms_median = bench.wall_ms.median;
                row.error = error;
            }
            Err(e) => row.failure = Some(e.to_string()),
        }
        partial
            .write_all(csv_line(&row).as_bytes())
            .and_then(|()| partial.flush())
            .map_err(|e| io_error(&partial_path, e))?;
        rows.push(row);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let measured: Vec<&SweepRow> = rows.iter().filter(|r| r.failure.is_none()).collect();
    let csv = header + &rows.iter().map(csv_line).collect::<String>();
    let json = serde_json::to_string_pretty(&results_json(base, &device, options, &rows)).map_err(
        |e| Error::Output {
            path: json_path.clone(),
            message: e.to_string(),
        },
    )?;
    outputs.commit(&[
        csv.into_bytes(),
        (json + "\n").into_bytes(),
        plots::error_vs_time_png(&measured, &plot_paths[0], true)?,
        plots::time_vs_samples_png(&measured, &plot_paths[1], true)?,
    ])?;
    drop(partial);
    // The whole set is in place: the rows measured so far are no longer needed.
    let _ = std::fs::remove_file(&partial_path);
    Ok(SweepResult {
        rows,
        csv: csv_path,
        json: json_path,
        plots: plot_paths.to_vec(),
    })
}

/// Where a running sweep appends each row as it is measured (module notes).
pub const PARTIAL_CSV: &str = "results.partial.csv";

/// The CSV's first line: the index, a `vary_KEY` column per axis, the measurements, the
/// failure.
fn csv_header(axes: &[Axis]) -> String {
    let mut header: Vec<String> = vec!["index".into()];
    header.extend(axes.iter().map(|a| format!("vary_{}", a.key)));
    header.extend(CSV_FIXED.iter().map(|s| s.to_string()));
    header.push("failure".into());
    header.join(",") + "\n"
}

/// Creates (or empties) `path` for writing; a symbolic link there is replaced, not followed.
fn create_replacing(path: &Path) -> std::io::Result<File> {
    if std::fs::symlink_metadata(path).is_ok_and(|meta| meta.file_type().is_symlink()) {
        std::fs::remove_file(path)?;
    }
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    not_following_links(&mut options).open(path)
}

/// `options` that refuse to open a symbolic link (`O_NOFOLLOW`) rather than its target.
fn not_following_links(options: &mut std::fs::OpenOptions) -> &mut std::fs::OpenOptions {
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.custom_flags(libc::O_NOFOLLOW);
    }
    options
}

/// A sweep's hold on its output directory (module notes), released when dropped or when the
/// process ends.
struct SweepLock {
    _file: File,
}

impl SweepLock {
    const NAME: &'static str = ".dvr-sweep.lock";

    /// Takes the lock on `dir`, or says which process holds it.
    fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(Self::NAME);
        let mut options = std::fs::OpenOptions::new();
        options.read(true).write(true).create(true).truncate(false);
        let mut file = not_following_links(&mut options)
            .open(&path)
            .map_err(|e| io_error(&path, e))?;
        #[cfg(unix)]
        {
            use std::io::{Read as _, Seek as _};
            use std::os::unix::io::AsRawFd as _;
            // SAFETY: `file` is an open descriptor for as long as the call.
            let locked = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
            if locked != 0 {
                let error = std::io::Error::last_os_error();
                if error.kind() != std::io::ErrorKind::WouldBlock {
                    return Err(io_error(&path, error));
                }
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                let pid = if holder.is_empty() { "unknown" } else { holder };
                return Err(Error::Output {
                    path: dir.to_path_buf(),
                    message: format!(
                        "another dvr sweep (pid {pid}) is writing its results here; wait for it to end or give another --out"
                    ),
                });
            }
            file.set_len(0)
                .and_then(|()| file.rewind())
                .and_then(|()| write!(file, "{}", std::process::id()))
                .and_then(|()| file.flush())
                .map_err(|e| io_error(&path, e))?;
        }
        Ok(Self { _file: file })
    }
}

fn describe(combo: &[(String, String)]) -> String {
    if combo.is_empty() {
        return "the scene as it is".to_string();
    }
    combo
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

fn results_json(base: &Scene, device: &str, options: &SweepOptions, rows: &[SweepRow]) -> Value {
    let axes: Vec<Value> = options
        .axes
        .iter()
        .map(|a| json!({"key": a.key, "values": a.values}))
        .collect();
    json!({
        "device": device,
        "width": base.camera.width,
        "height": base.camera.height,
        "frames": options.bench.frames,
        "warmup": options.bench.warmup,
        "axes": axes,
        "combinations": combinations(&options.axes).len(),
        "error_channels": "rgb",
        "rows": rows.iter().map(SweepRow::to_json).collect::<Vec<_>>(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn axes_and_combinations() -> Result<()> {
        let a = Axis::parse("step=0.1,0.2")?;
        let b = Axis::parse("framebuffer = rgba8, rgba16f,rgba32f")?;
        assert_eq!(b.values, ["rgba8", "rgba16f", "rgba32f"]);
        let combos = combinations(&[a, b]);
        assert_eq!(combos.len(), 6);
        assert_eq!(combos[1][0].1, "0.1");
        assert_eq!(combos[1][1].1, "rgba16f");
        assert_eq!(combinations(&[]), vec![Vec::new()]);
        assert!(Axis::parse("colour=red").is_err());
        assert!(Axis::parse("step").is_err());
        assert!(Axis::parse("step=").is_err());
        assert_eq!(Axis::parse("early-termination=1")?.key, "early_termination");
        assert_eq!(Axis::parse_all(&["step=0.1", "method=raycast"])?.len(), 2);
        let twice = Axis::parse_all(&["step=0.1", "early_termination=1", "step=0.2"]);
        assert!(twice.is_err_and(|e| e.to_string().contains("step: given twice")));
        assert!(
            Axis::parse_all(&["step=0.1", "early-termination=1", "early_termination=0.9"]).is_err()
        );
        Ok(())
    }

    #[test]
    fn presets_and_explicit_keys() -> Result<()> {
        let combo = vec![
            ("method".to_string(), "rc-beta".to_string()),
            ("early_termination".to_string(), "0.9".to_string()),
        ];
        let o = overrides_for(&combo)?;
        assert_eq!(o.method.as_deref(), Some("raycast"));
        assert_eq!(o.early_termination, Some(0.9));
        assert_eq!(o.empty_space_skipping, Some(true));
        let o = overrides_for(&[("method".to_string(), "slice3d".to_string())])?;
        assert_eq!(o.method.as_deref(), Some("slice3d"));
        assert!(overrides_for(&[("step".to_string(), "x".to_string())]).is_err());
        Ok(())
    }

    #[test]
    fn csv_quoting() {
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(csv_field("plain"), "plain");
    }
}

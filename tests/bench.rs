//! The experiment harness: `dvr bench` (scene, fill rate), `dvr sweep`, the course's table and
//! the plots. No timing is asserted: these check that the harness runs, that its JSON has its
//! keys, that a sweep writes one row per combination, and that the error it reports matches an
//! independent computation.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::{run_dvr, scratch_dir, with_context};
use dvr::bench::harness::{orbit_camera, BenchOptions};
use dvr::bench::plots;
use dvr::bench::stats::{ImageError, Summary};
use dvr::bench::sweep::{run_sweep, Axis, SweepOptions, SweepRow};
use dvr::bench::table::{format_table, run_table, TableOptions, PRESETS};
use dvr::headless::render_scene;
use dvr::model::{Method, Sampling};
use dvr::scene::Scene;
use glam::DVec3;

const SCENE: &str = r#"
[volume]
synthetic = "sphere"
size = [24, 24, 24]

[transfer]
points = [[0.0, 0,0,0, 0.0], [0.5, 1.0,0.5,0.2, 0.05], [1.0, 1,1,1, 0.3]]

[camera]
eye = [1.2, 0.8, 1.9]
width = 40
height = 32

[render]
method = "slice3d"
compositing = "under"
step = 0.015625
background = [0.1, 0.1, 0.2]
framebuffer = "rgba32f"
"#;

fn write_scene(dir: &Path) {
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
}

fn assert_clean_success(output: &Output) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "dvr failed: {stderr}");
    assert!(
        !stderr.contains("[vulkan error"),
        "validation errors: {stderr}"
    );
    String::from_utf8_lossy(&output.stdout).into_owned()
}

fn last_json_line(stdout: &str) -> serde_json::Value {
    let line = stdout.lines().last().expect("stdout has lines");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("last line is not JSON ({e}): {line}"))
}

fn assert_one_line_error(output: &Output, needle: &str) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "stderr: {stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "one line: {stderr}");
    assert!(stderr.contains(needle), "{needle:?} in {stderr}");
}

#[test]
fn bench_json_has_its_keys() {
    let dir = scratch_dir("bench", "json");
    write_scene(&dir);
    for method in ["slice3d", "raycast", "raycast-multipass"] {
        let output = run_dvr(
            &[
                "bench",
                "scene.toml",
                "--frames",
                "2",
                "--warmup",
                "1",
                "--orbit",
                "15",
                "--method",
                method,
                "--json",
                "--exr",
                "last.exr",
            ],
            &dir,
        );
        let stdout = assert_clean_success(&output);
        assert!(stdout.contains("median"), "{stdout}");
        let json = last_json_line(&stdout);
        for key in [
            "gpu_ms_median",
            "gpu_ms_min",
            "gpu_ms_max",
            "wall_ms_median",
            "cpu_record_us_median",
            "fragments",
            "samples",
            "method",
            "framebuffer",
            "width",
            "height",
            "device",
            "passes",
            "report",
        ] {
            assert!(json.get(key).is_some(), "{method}: no {key} in {json}");
        }
        // What the scene built (issue 16): the volume among the resources, the total theirs.
        let report = &json["report"];
        let resources = report["resources"].as_array().expect("report.resources");
        assert!(resources.iter().any(|r| r["name"] == "volume"), "{report}");
        let total: u64 = resources.iter().filter_map(|r| r["bytes"].as_u64()).sum();
        assert_eq!(report["total_bytes"].as_u64(), Some(total), "{report}");
        assert!(!report["pipelines"]
            .as_array()
            .expect("pipelines")
            .is_empty());
        assert_eq!(json["method"], method);
        // The passes split the frame: their medians add up to about the frame's.
        let passes = json["passes"].as_array().expect("passes");
        assert!(!passes.is_empty(), "{json}");
        let sum: f64 = passes
            .iter()
            .filter_map(|p| p["gpu_ms_median"].as_f64())
            .sum();
        let frame = json["gpu_ms_median"].as_f64().unwrap_or(0.0);
        assert!(
            sum > 0.5 * frame && sum < 1.5 * frame,
            "passes {sum} vs frame {frame}"
        );
        let last = image::open(dir.join("last.exr")).expect("the last frame as EXR");
        assert_eq!((last.width(), last.height()), (40, 32));
        assert_eq!(json["framebuffer"], "rgba32f");
        assert_eq!(json["width"], 40);
        assert_eq!(json["height"], 32);
        assert_eq!(json["per_frame"].as_array().map(Vec::len), Some(2));
        assert!(json["gpu_ms_median"].as_f64().is_some_and(|t| t > 0.0));
        assert!(json["samples"].as_u64().is_some_and(|s| s > 0));
        // Slicing benches report their efficiency against the roofline.
        let efficiency = &json["efficiency"];
        assert_eq!(method == "slice3d", efficiency.is_object(), "{json}");
        if method == "slice3d" {
            assert!(efficiency["efficiency"].as_f64().is_some_and(|e| e > 0.0));
            assert_eq!(efficiency["blend"], "under");
            assert_eq!(efficiency["shader"], "fetch");
        }
    }
}

#[test]
fn fill_rate_reports_every_blend_and_shader() {
    let dir = scratch_dir("bench", "fill");
    let output = run_dvr(
        &[
            "bench",
            "--fill-rate",
            "--framebuffer",
            "rgba16f",
            "--width",
            "32",
            "--height",
            "24",
            "--layers",
            "4",
            "--frames",
            "1",
            "--warmup",
            "0",
            "--json",
        ],
        &dir,
    );
    let stdout = assert_clean_success(&output);
    let json = last_json_line(&stdout);
    let results = json["results"].as_array().expect("results");
    assert_eq!(results.len(), 3 * 4, "{json}");
    for blend in ["none", "over", "under", "max"] {
        for shader in ["trivial", "fetch", "extremum"] {
            let result = results
                .iter()
                .find(|r| r["blend"] == blend && r["shader"] == shader)
                .unwrap_or_else(|| panic!("no {shader} {blend} in {json}"));
            assert_eq!(result["framebuffer"], "rgba16f");
            assert_eq!(result["fragments"], 32 * 24 * 4);
            assert!(result["fragments_per_s"].as_f64().is_some_and(|r| r > 0.0));
        }
    }
}

#[test]
fn bad_bench_and_sweep_input_is_one_line() {
    let dir = scratch_dir("bench", "errors");
    write_scene(&dir);
    assert_one_line_error(&run_dvr(&["bench"], &dir), "needs a scene file");
    assert_one_line_error(
        &run_dvr(&["bench", "--fill-rate", "--method", "raycast"], &dir),
        "--method",
    );
    assert_one_line_error(
        &run_dvr(&["bench", "--fill-rate", "--framebuffer", "rgb9"], &dir),
        "rgb9",
    );
    assert_one_line_error(
        &run_dvr(&["bench", "scene.toml", "--method", "reference"], &dir),
        "scene.toml",
    );
    assert_one_line_error(&run_dvr(&["bench", "missing.toml"], &dir), "missing.toml");
    assert_one_line_error(
        &run_dvr(&["bench", "scene.toml", "--frames", "0"], &dir),
        "--frames",
    );
    assert_one_line_error(
        &run_dvr(
            &["sweep", "scene.toml", "--vary", "colour=red", "--out", "o"],
            &dir,
        ),
        "colour",
    );
    assert_one_line_error(
        &run_dvr(
            &["sweep", "scene.toml", "--vary", "step=-1", "--out", "o"],
            &dir,
        ),
        "scene.toml",
    );
}

#[test]
fn sweep_writes_one_row_per_combination_and_plots() {
    let dir = scratch_dir("bench", "sweep");
    write_scene(&dir);
    let output = run_dvr(
        &[
            "sweep",
            "scene.toml",
            "--vary",
            "step=0.03,0.015",
            "--vary",
            "method=slicing,rc-beta",
            "--vary",
            "framebuffer=rgba8,rgba32f",
            "--out",
            "out",
            "--frames",
            "1",
            "--warmup",
            "0",
        ],
        &dir,
    );
    assert_clean_success(&output);
    let out = dir.join("out");
    let csv = std::fs::read_to_string(out.join("results.csv")).expect("results.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 1 + 8, "{csv}");
    let header: Vec<&str> = lines[0].split(',').collect();
    for column in [
        "vary_step",
        "vary_method",
        "vary_framebuffer",
        "gpu_ms_median",
        "rmse",
        "max_abs",
        "psnr_db",
    ] {
        assert!(header.contains(&column), "{column} in {header:?}");
    }
    let rmse = header
        .iter()
        .position(|c| *c == "rmse")
        .expect("rmse column");
    for line in &lines[1..] {
        let fields: Vec<&str> = line.split(',').collect();
        assert_eq!(fields.len(), header.len(), "{line}");
        let value: f64 = fields[rmse].parse().expect("rmse is a number");
        assert!(value.is_finite() && value >= 0.0, "{line}");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).expect("json"))
            .expect("results.json parses");
    assert_eq!(json["rows"].as_array().map(Vec::len), Some(8));
    assert_eq!(json["rows"][3]["params"]["framebuffer"], "rgba32f");
    assert_eq!(json["rows"][3]["method"], "raycast");
    for plot in ["error_vs_time.png", "time_vs_samples.png"] {
        let image = image::open(out.join(plot)).expect("plot is a PNG");
        assert!(image.width() >= 400 && image.height() >= 300);
    }
}

/// The sweep's error for one combination against one computed here: the GPU image from
/// `render_scene`, the reference at a quarter voxel, RMSE / max / PSNR over RGB by hand.
#[test]
fn sweep_error_matches_an_independent_computation() {
    let dir = scratch_dir("bench", "independent");
    with_context(|ctx| {
        let base = Scene::parse(SCENE, &dir, &dir.join("scene.toml")).expect("scene");
        let volume = base.load_volume().expect("volume");
        let options = SweepOptions {
            axes: vec![
                Axis::parse("method=slice3d,raycast").expect("axis"),
                Axis::parse("step=0.02").expect("axis"),
            ],
            out_dir: dir.join("out"),
            bench: BenchOptions {
                frames: 1,
                warmup: 0,
                orbit_deg: 0.0,
            },
            progress: false,
        };
        let result = run_sweep(ctx, &base, &volume, &options).expect("sweep");
        assert_eq!(result.rows.len(), 2);
        let mut reference_scene = base.clone();
        reference_scene.render.method = Method::Reference;
        reference_scene.render.sampling = Sampling::Step(0.25 / 24.0);
        let reference = render_scene(None, &reference_scene, &volume)
            .expect("reference")
            .image;
        for (row, method) in result.rows.iter().zip([Method::Slice3d, Method::Raycast]) {
            assert!(row.failure.is_none(), "{row:?}");
            let mut scene = base.clone();
            scene.render.method = method;
            scene.render.sampling = Sampling::Step(0.02);
            let image = render_scene(Some(ctx), &scene, &volume)
                .expect("render")
                .image;
            let (mut sum, mut max, mut n) = (0.0f64, 0.0f64, 0usize);
            for (a, b) in image.pixels.iter().zip(&reference.pixels) {
                for c in 0..3 {
                    let d = f64::from(a[c]) - f64::from(b[c]);
                    sum += d * d;
                    max = max.max(d.abs());
                    n += 1;
                }
            }
            let rmse = (sum / n as f64).sqrt();
            let psnr = 20.0 * (1.0 / rmse).log10();
            println!(
                "{method}: sweep {:?}, here rmse {rmse} max {max} psnr {psnr}",
                row.error
            );
            assert!(rmse > 0.0);
            assert!(
                (row.error.rmse - rmse).abs() <= 1e-9 + 1e-6 * rmse,
                "{method}"
            );
            assert!((row.error.max_abs - max).abs() <= 1e-9, "{method}");
            assert!((row.error.psnr_db - psnr).abs() <= 1e-6, "{method}");
        }
    });
}

#[test]
fn table_runs_every_preset_on_every_stand_in() {
    with_context(|ctx| {
        let options = TableOptions {
            width: 24,
            height: 24,
            synthetic_size: 16,
            bench: BenchOptions {
                frames: 1,
                warmup: 0,
                orbit_deg: 0.0,
            },
            colin27: PathBuf::from("/nonexistent/ch2.nii.gz"),
        };
        let cells = run_table(ctx, &options, |_| {}).expect("table");
        assert_eq!(cells.len(), 3 * PRESETS.len());
        assert!(cells.iter().all(|c| c.fps > 0.0));
        let text = format_table(&cells);
        for name in ["aneurysm", "foot", "engine", "RC-β"] {
            assert!(text.contains(name), "{text}");
        }
        assert_eq!(text.lines().count(), 2 + 3, "{text}");
    });
}

#[test]
fn plots_are_written_with_and_without_text() {
    let dir = scratch_dir("bench", "plots");
    let row = |index: usize, label: &str, ms: f64, rmse: f64| SweepRow {
        index,
        params: vec![],
        label: label.into(),
        method: label.into(),
        framebuffer: "rgba16f".into(),
        step: Some(0.01),
        slices: None,
        samples: Some(1000 * index as u64 + 10),
        fragments: None,
        gpu_ms: Summary {
            min: ms,
            median: ms,
            max: ms,
        },
        wall_ms_median: ms,
        error: ImageError {
            rmse,
            max_abs: rmse,
            psnr_db: -20.0 * rmse.log10(),
        },
        failure: None,
    };
    let rows = [
        row(0, "a", 1.0, 1e-2),
        row(1, "a", 2.0, 1e-3),
        row(2, "b", 1.5, 5e-3),
        row(3, "b", 3.0, 0.0), // not drawable on a log axis: left out, not an error
    ];
    let refs: Vec<&SweepRow> = rows.iter().collect();
    for text in [false, true] {
        let a = plots::error_vs_time_with(&refs, &dir.join(format!("e{text}.png")), text)
            .expect("error plot");
        let b = plots::time_vs_samples_with(&refs, &dir.join(format!("t{text}.png")), text)
            .expect("time plot");
        for path in [a, b] {
            assert!(image::open(&path).is_ok(), "{}", path.display());
        }
    }
    // An empty sweep still draws (empty) plots.
    plots::error_vs_time_with(&[], &dir.join("empty.png"), false).expect("empty plot");
}

#[test]
fn orbit_turns_the_eye_about_the_target() {
    let scene = Scene::parse(SCENE, Path::new("."), Path::new("scene.toml")).expect("scene");
    let camera = scene.camera;
    let turned = orbit_camera(&camera, 90.0);
    let radius = (camera.eye - camera.target).length();
    assert!(((turned.eye - turned.target).length() - radius).abs() < 1e-12);
    // About +y: the height stays, the horizontal offset turns by 90 degrees.
    assert!((turned.eye.y - camera.eye.y).abs() < 1e-12);
    let horizontal = |v: DVec3| DVec3::new(v.x, 0.0, v.z);
    assert!(horizontal(turned.eye).dot(horizontal(camera.eye)).abs() < 1e-12);
    assert!(orbit_camera(&camera, 360.0).eye.distance(camera.eye) < 1e-12);
}

/// `benches/scenes/*.toml` are the table's scenes, so `dvr bench`, `dvr sweep` and
/// `docs/PERFORMANCE.md` can name them.
#[test]
fn scene_files_match_the_table() {
    let options = TableOptions::default();
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/scenes");
    let sets = dvr::bench::table::datasets(&options).expect("datasets");
    assert!(sets.len() >= 3);
    for (name, scene) in sets {
        let file = Scene::load(&dir.join(format!("{name}.toml"))).expect("scene file");
        assert_eq!(file.volume, scene.volume, "{name}");
        assert_eq!(file.transfer, scene.transfer, "{name}");
        assert_eq!(file.camera, scene.camera, "{name}");
        assert_eq!(file.render, scene.render, "{name}");
    }
}

/// A sweep killed part-way keeps whole rows: every CSV line it wrote is complete, and the
/// JSON beside it parses and holds those rows (or all but the one being written).
#[test]
fn an_interrupted_sweep_keeps_what_it_measured() {
    let dir = scratch_dir("bench", "interrupted");
    write_scene(&dir);
    let steps: Vec<String> = (0..40)
        .map(|k| format!("{}", 0.03 - 0.0005 * k as f64))
        .collect();
    let vary = format!("step={}", steps.join(","));
    let mut child = Command::new(env!("CARGO_BIN_EXE_dvr"))
        .args([
            "sweep",
            "scene.toml",
            "--vary",
            &vary,
            "--vary",
            "method=slicing,rc",
        ])
        .args(["--out", "out", "--frames", "1", "--warmup", "0"])
        .current_dir(&dir)
        .env("DVR_VALIDATION", "0")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("start dvr sweep");
    let csv_path = dir.join("out").join("results.csv");
    let started = std::time::Instant::now();
    loop {
        let rows = std::fs::read_to_string(&csv_path).map_or(0, |t| t.lines().count());
        let exited = child.try_wait().expect("poll dvr").is_some();
        if rows >= 3 || exited || started.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
    let csv = std::fs::read_to_string(&csv_path).expect("results.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert!(csv.ends_with('\n'), "the last row is complete");
    let columns = lines[0].split(',').count();
    for line in &lines[1..] {
        assert_eq!(line.split(',').count(), columns, "{line}");
    }
    let rows = lines.len() - 1;
    assert!((1..=80).contains(&rows), "{rows} rows");
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("out").join("results.json")).expect("results.json"),
    )
    .expect("results.json parses");
    let json_rows = json["rows"].as_array().map_or(0, Vec::len);
    assert!(
        json_rows == rows || json_rows + 1 == rows,
        "{json_rows} vs {rows}"
    );
}

/// Any method the scene renderer has is benched the same way: a scene with shadows renders
/// with half-angle slicing, which the bench reports (without a slicing efficiency: its
/// fragments include the light buffer's).
#[test]
fn bench_reports_the_method_that_renders() {
    let dir = scratch_dir("bench", "halfangle");
    let scene = format!("{SCENE}\n[shadow]\nlight_dir = [-1.0, -1.0, -1.0]\n");
    std::fs::write(dir.join("scene.toml"), scene).expect("scene");
    let output = run_dvr(
        &[
            "bench",
            "scene.toml",
            "--frames",
            "1",
            "--warmup",
            "0",
            "--json",
        ],
        &dir,
    );
    let json = last_json_line(&assert_clean_success(&output));
    assert_eq!(json["method"], "halfangle", "{json}");
    assert!(json["efficiency"].is_null(), "{json}");
    assert!(json["slices"].as_u64().is_some_and(|s| s > 0), "{json}");
}

/// `--azimuth` turns the camera as `orbit` does, for `render` and as a sweep axis: the render
/// at 90 degrees is the scene's own render from the turned eye, and a sweep over it writes a
/// row per angle with the angle in its `vary_azimuth` column.
#[test]
fn azimuth_turns_the_camera_in_render_and_sweep() {
    let dir = scratch_dir("bench", "azimuth");
    write_scene(&dir);
    let scene = Scene::parse(SCENE, Path::new("."), Path::new("scene.toml")).expect("scene");
    let turned = orbit_camera(&scene.camera, 90.0);
    let eye = format!(
        "eye = [{}, {}, {}]",
        turned.eye.x, turned.eye.y, turned.eye.z
    );
    let moved = SCENE.replace("eye = [1.2, 0.8, 1.9]", &eye);
    assert_ne!(moved, SCENE);
    std::fs::write(dir.join("moved.toml"), moved).expect("scene");
    let by_flag = run_dvr(
        &["render", "scene.toml", "-o", "flag.png", "--azimuth", "90"],
        &dir,
    );
    assert_clean_success(&by_flag);
    let by_eye = run_dvr(&["render", "moved.toml", "-o", "eye.png"], &dir);
    assert_clean_success(&by_eye);
    let load = |name: &str| {
        dvr::testing::load_image(&dir.join(name))
            .expect("png")
            .image
    };
    let same = dvr::testing::compare(
        &load("flag.png"),
        &load("eye.png"),
        &dvr::testing::CompareBounds::uniform(1.5 / 255.0),
    )
    .expect("compare");
    assert_eq!(same.failing, 0, "{}", same.summary());
    let sweep = run_dvr(
        &[
            "sweep",
            "scene.toml",
            "--vary",
            "azimuth=0,45,90",
            "--out",
            "sweep",
            "--frames",
            "1",
            "--warmup",
            "0",
        ],
        &dir,
    );
    assert_clean_success(&sweep);
    let csv = std::fs::read_to_string(dir.join("sweep/results.csv")).expect("csv");
    let header: Vec<&str> = csv.lines().next().expect("header").split(',').collect();
    let column = header
        .iter()
        .position(|h| *h == "vary_azimuth")
        .expect("vary_azimuth");
    let angles: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(column).expect("cell"))
        .collect();
    assert_eq!(angles, ["0", "45", "90"]);
}

/// `--preset accumulation`: slices 2 to 8192 in powers of two, every framebuffer format, both
/// orders; an unknown preset is refused by name.
#[test]
fn the_accumulation_preset_spans_the_slice_counts_and_formats() {
    let axes = dvr::bench::sweep_preset("accumulation").expect("preset");
    let slices: Vec<u32> = axes[0]
        .strip_prefix("slices=")
        .expect("slices axis")
        .split(',')
        .map(|n| n.parse().expect("count"))
        .collect();
    assert_eq!(slices.first(), Some(&2));
    assert_eq!(slices.last(), Some(&8192));
    assert!(slices.windows(2).all(|w| w[1] == 2 * w[0]), "{slices:?}");
    assert_eq!(axes[1], "framebuffer=rgba8,rgba16f,rgba32f");
    assert_eq!(axes[2], "compositing=under,over");
    let refused = dvr::bench::sweep_preset("everything").expect_err("unknown preset");
    assert!(refused.to_string().contains("accumulation"), "{refused}");
}

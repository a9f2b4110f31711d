//! The experiment harness from the command line: `dvr bench` (scene, fill rate) and
//! `dvr sweep`. No timing is asserted: these check that the harness runs, that its JSON has
//! its keys, that a sweep writes one row per combination and plots, and that bad input is one
//! line. The harness's own parts (the sweep's error against an independent computation, the
//! course's table, the plots, the orbit, the presets) are the binary's unit tests
//! (`src/bin/dvr/bench/tests.rs`).

mod common;

use std::path::Path;
use std::process::{Command, Output};

use common::{bench_scene_text as scene_text, run_dvr, scratch_dir};
use dvr::scene::Scene;

fn write_scene(dir: &Path) {
    std::fs::write(dir.join("scene.toml"), scene_text()).expect("scene");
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
    let scene = format!(
        "{}\n[shadow]\nlight_dir = [-1.0, -1.0, -1.0]\n",
        scene_text()
    );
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
    let text = scene_text();
    let scene = Scene::parse(&text, Path::new("."), Path::new("scene.toml")).expect("scene");
    let turned = scene.camera.orbited(90.0);
    let eye = format!(
        "eye = [{}, {}, {}]",
        turned.eye.x, turned.eye.y, turned.eye.z
    );
    let moved = text.replace("eye = [1.2, 0.8, 1.9]", &eye);
    assert_ne!(moved, text);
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

//! The `dvr` command line: renders a scene to PNG and EXR, applies flag overrides, renders the
//! demo, and turns bad input into one line on stderr and an exit code that is not a panic's.

mod common;

use std::path::PathBuf;
use std::process::Output;

use common::{assert_refused, run_dvr, scratch_dir};

use common::SPHERE_SCENE as SCENE;

fn assert_clean_success(output: &Output) {
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "dvr failed: {stderr}");
    assert!(
        !stderr.contains("[vulkan error"),
        "validation errors: {stderr}"
    );
}

/// docs/MODEL.md §7: the PNG is opaque RGB, `--png-alpha` adds the coverage; both are the EXR
/// rounded.
#[test]
fn render_writes_png_and_exr_that_agree() {
    let dir = scratch_dir("cli", "render");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    let output = run_dvr(
        &["render", "scene.toml", "-o", "out.png", "--exr", "out.exr"],
        &dir,
    );
    assert_clean_success(&output);
    let with_alpha = run_dvr(
        &["render", "scene.toml", "-o", "alpha.png", "--png-alpha"],
        &dir,
    );
    assert_clean_success(&with_alpha);
    let png = image::open(dir.join("out.png")).expect("png");
    assert_eq!(png.color(), image::ColorType::Rgb8, "an opaque RGB PNG");
    let png = png.to_rgb8();
    let alpha = image::open(dir.join("alpha.png")).expect("png");
    assert_eq!(
        alpha.color(),
        image::ColorType::Rgba8,
        "--png-alpha adds alpha"
    );
    let alpha = alpha.to_rgba8();
    let exr = image::open(dir.join("out.exr")).expect("exr").to_rgba32f();
    assert_eq!(png.dimensions(), (48, 40));
    assert_eq!(exr.dimensions(), (48, 40));
    for ((p, a), e) in png.pixels().zip(alpha.pixels()).zip(exr.pixels()) {
        for c in 0..4 {
            let encoded = dvr::output::encode_unorm8(e[c]);
            assert_eq!(a[c], encoded, "PNG = round(clamp(EXR) * 255)");
            if c < 3 {
                assert_eq!(p[c], encoded, "PNG = round(clamp(EXR) * 255)");
            }
        }
    }
    // The corner pixel misses the volume: background, alpha 0.
    let corner = exr.get_pixel(0, 0);
    assert!((corner[0] - 0.1).abs() < 1e-6 && (corner[2] - 0.2).abs() < 1e-6 && corner[3] == 0.0);
}

#[test]
fn flags_override_the_scene_and_the_reference_agrees() {
    let dir = scratch_dir("cli", "flags");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    let gpu = run_dvr(
        &[
            "render",
            "scene.toml",
            "-o",
            "gpu.png",
            "--exr",
            "gpu.exr",
            "--width",
            "32",
            "--height",
            "24",
            "--step",
            "0.00390625",
        ],
        &dir,
    );
    assert_clean_success(&gpu);
    let cpu = run_dvr(
        &[
            "render",
            "scene.toml",
            "-o",
            "cpu.png",
            "--exr",
            "cpu.exr",
            "--width",
            "32",
            "--height",
            "24",
            "--method",
            "reference",
        ],
        &dir,
    );
    assert_clean_success(&cpu);
    let gpu = image::open(dir.join("gpu.exr")).expect("exr").to_rgba32f();
    let cpu = image::open(dir.join("cpu.exr")).expect("exr").to_rgba32f();
    assert_eq!(gpu.dimensions(), (32, 24));
    let worst = gpu
        .pixels()
        .zip(cpu.pixels())
        .flat_map(|(g, c)| (0..4).map(move |i| (g[i] - c[i]).abs()))
        .fold(0.0f32, f32::max);
    assert!(worst < 2e-3, "slice3d vs reference: {worst}");
}

#[test]
fn demo_renders_without_input() {
    let dir = scratch_dir("cli", "demo");
    let output = run_dvr(&["demo", "--width", "64", "--height", "64"], &dir);
    assert_clean_success(&output);
    let demo = image::open(dir.join("demo.png"))
        .expect("demo.png")
        .to_rgb8();
    assert_eq!(demo.dimensions(), (64, 64));
    assert!(
        demo.pixels().any(|p| p.0 != [0, 0, 0]),
        "the demo shows something over its black background"
    );
}

#[test]
fn bad_input_gives_one_line_and_no_panic() {
    let dir = scratch_dir("cli", "bad");
    // (scene file, its text, extra flags, what the one line must name)
    let cases: &[(&str, &str, &[&str], &str)] = &[
        ("syntax.toml", "[volume\nsynthetic = 1", &[], "line 1"),
        (
            "unsorted.toml",
            &SCENE.replace(
                "[0.5, 1.0,0.5,0.2, 0.05], [1.0",
                "[1.0, 1.0,0.5,0.2, 0.05], [0.5",
            ),
            &[],
            "sorted",
        ),
        (
            "zero-width.toml",
            &SCENE.replace("width = 48", "width = 0"),
            &[],
            "camera.width",
        ),
        (
            "method.toml",
            &SCENE.replace("\"slice3d\"", "\"teapot\""),
            &[],
            "teapot",
        ),
        (
            "missing-raw.toml",
            &SCENE.replace(
                "synthetic = \"sphere\"\nsize = [32, 32, 32]",
                "path = \"nothing.raw\"",
            ),
            &[],
            "nothing.raw",
        ),
        ("flag.toml", SCENE, &["--step", "-1"], "--step"),
        ("huge.toml", SCENE, &["--width", "100000"], "--width"),
    ];
    for (file, text, extra, named) in cases {
        std::fs::write(dir.join(file), text).expect("scene");
        let mut args = vec!["render", file, "-o", "out.png"];
        args.extend_from_slice(extra);
        let output = run_dvr(&args, &dir);
        let stderr = String::from_utf8_lossy(&output.stderr);
        let code = output.status.code();
        assert!(
            code.is_some() && code != Some(0) && code != Some(101),
            "{file}: exit {code:?}, {stderr}"
        );
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.is_empty()).collect();
        assert_eq!(lines.len(), 1, "{file}: expected one line, got {stderr}");
        assert!(
            lines[0].contains(named),
            "{file}: the message names {named}: {}",
            lines[0]
        );
        let names_a_file = lines[0].contains(file) || lines[0].contains("nothing.raw");
        assert!(
            names_a_file,
            "{file}: the message names the file: {}",
            lines[0]
        );
        println!("{file}: {}", lines[0]);
    }
    let output = run_dvr(&["render", "absent.toml", "-o", "out.png"], &dir);
    assert_eq!(output.status.code(), Some(2));
}

#[test]
fn every_gpu_method_renders_through_the_command_line() {
    let dir = scratch_dir("cli", "methods");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    let shadow = format!("{SCENE}\n[shadow]\nlight_dir = [0.0, -1.0, 0.0]\n");
    std::fs::write(dir.join("shadow.toml"), shadow).expect("scene");
    let shaded = format!("{SCENE}\n[shading]\ngradients = \"precomputed\"\n");
    std::fs::write(dir.join("shaded.toml"), shaded).expect("scene");
    let reference = run_dvr(
        &[
            "render",
            "scene.toml",
            "-o",
            "ref.png",
            "--exr",
            "ref.exr",
            "--method",
            "reference",
        ],
        &dir,
    );
    assert_clean_success(&reference);
    let expected = image::open(dir.join("ref.exr")).expect("exr").to_rgba32f();
    for (scene, method) in [
        ("scene.toml", "raycast"),
        ("scene.toml", "raycast-multipass"),
        ("shaded.toml", "raycast"),
        ("shaded.toml", "slice3d"),
        ("shadow.toml", "halfangle"),
        ("shadow.toml", "slice3d"),
    ] {
        let out = format!("{method}.exr");
        let output = run_dvr(
            &[
                "render", scene, "-o", "out.png", "--exr", &out, "--method", method,
            ],
            &dir,
        );
        assert_clean_success(&output);
        let stderr = String::from_utf8_lossy(&output.stderr);
        let shown = if scene == "shadow.toml" {
            "halfangle"
        } else {
            method
        };
        assert!(stderr.contains(shown), "{scene} {method}: {stderr}");
        let image = image::open(dir.join(&out)).expect("exr").to_rgba32f();
        assert_eq!(image.dimensions(), (48, 40));
        if scene == "scene.toml" {
            let worst = image
                .pixels()
                .zip(expected.pixels())
                .flat_map(|(a, b)| (0..4).map(move |i| (a[i] - b[i]).abs()))
                .fold(0.0f32, f32::max);
            assert!(worst < 2e-2, "{method} vs reference: {worst}");
        }
    }
    let output = run_dvr(
        &[
            "render",
            "scene.toml",
            "-o",
            "out.png",
            "--method",
            "halfangle",
        ],
        &dir,
    );
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("[shadow]") && stderr.lines().count() == 1,
        "{stderr}"
    );
    // What the GPU cannot do as asked it renders another way, and says so.
    for (scene, method, renders, warned) in [
        ("shadow.toml", "raycast", "halfangle", "casts no shadows"),
        (
            "shadow.toml",
            "slice3d --compositing mip",
            "slice3d",
            "without the [shadow] light",
        ),
        ("shadow.toml", "slice2d", "halfangle", "casts no shadows"),
    ] {
        let mut args = vec!["render", scene, "-o", "out.png", "--method"];
        args.extend(method.split(' '));
        let output = run_dvr(&args, &dir);
        assert_clean_success(&output);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(
            stderr.contains("warning") && stderr.contains(warned),
            "{method}: {stderr}"
        );
        assert!(
            stderr.contains(&format!("dvr: {renders} ")),
            "{method}: {stderr}"
        );
    }
}

#[test]
fn the_example_demo_scene_is_the_built_in_one() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/scenes/demo.toml");
    let text = std::fs::read_to_string(path).expect("examples/scenes/demo.toml");
    assert_eq!(
        text,
        dvr::scene::DEMO_SCENE,
        "regenerate it from DEMO_SCENE"
    );
    for scene in ["raycast.toml", "shadows.toml"] {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("examples/scenes")
            .join(scene);
        let loaded = dvr::scene::Scene::load(&path).expect("example scene parses");
        assert!(loaded.warnings.is_empty(), "{scene}: {:?}", loaded.warnings);
    }
}

/// `dvr compare`: one line of numbers; exit 0 within the bounds given (or with none), 1 beyond
/// them, 2 on bad input; `--diff` written whenever asked for.
#[test]
fn compare_prints_one_line_and_exits_by_the_bounds() {
    let dir = scratch_dir("cli", "compare");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    for (out, extra) in [("a", vec![]), ("b", vec!["--step", "0.015625"])] {
        let mut args = vec!["render", "scene.toml", "-o"];
        let png = format!("{out}.png");
        let exr = format!("{out}.exr");
        args.extend([png.as_str(), "--exr", exr.as_str()]);
        args.extend(extra);
        assert_clean_success(&run_dvr(&args, &dir));
    }
    let line = |output: &Output| String::from_utf8_lossy(&output.stdout).trim().to_owned();
    let code = |output: &Output| output.status.code();
    // Identical: PSNR inf, nothing fails.
    let same = run_dvr(&["compare", "a.exr", "a.exr", "--max-abs", "0"], &dir);
    assert_eq!(code(&same), Some(0), "{}", line(&same));
    assert_eq!(
        line(&same),
        "rmse=0.000000e0 max_abs=0.000000e0 psnr=inf failing=0/1920"
    );
    // A coarser step: some difference; no bound given is exit 0, and --diff is written.
    let loose = run_dvr(&["compare", "b.exr", "a.exr", "--diff", "d.png"], &dir);
    assert_eq!(code(&loose), Some(0));
    let summary = line(&loose);
    let fields: Vec<&str> = summary.split(' ').collect();
    assert_eq!(fields.len(), 4, "{summary}");
    let rmse: f64 = fields[0].trim_start_matches("rmse=").parse().expect("rmse");
    assert!(rmse > 0.0);
    assert!(dir.join("d.png").exists());
    // Bounds: RMSE just below what it is fails, just above passes; a threshold below the
    // largest difference fails unless the fraction allows the failing pixels.
    let below = format!("{}", rmse * 0.9);
    let above = format!("{}", rmse * 1.1);
    assert_eq!(
        code(&run_dvr(
            &["compare", "b.exr", "a.exr", "--rmse", &below],
            &dir
        )),
        Some(1)
    );
    assert_eq!(
        code(&run_dvr(
            &["compare", "b.exr", "a.exr", "--rmse", &above],
            &dir
        )),
        Some(0)
    );
    assert_eq!(
        code(&run_dvr(
            &["compare", "b.exr", "a.exr", "--max-abs", "1e-9"],
            &dir
        )),
        Some(1)
    );
    let all = [
        "compare",
        "b.exr",
        "a.exr",
        "--max-abs",
        "1e-9",
        "--fail-fraction",
        "1",
    ];
    assert_eq!(code(&run_dvr(&all, &dir)), Some(0));
    // PNG against EXR, in either order (RGB only: the PNG has no alpha).
    assert_eq!(
        code(&run_dvr(
            &["compare", "a.png", "a.exr", "--max-abs", "0.0025"],
            &dir
        )),
        Some(0)
    );
    assert_eq!(
        code(&run_dvr(
            &["compare", "a.exr", "a.png", "--max-abs", "0.0025"],
            &dir
        )),
        Some(0)
    );
    // Bad input: exit 2 with one line on stderr.
    std::fs::write(dir.join("junk.png"), b"not a png").expect("junk");
    let small = run_dvr(
        &["render", "scene.toml", "-o", "small.png", "--width", "8"],
        &dir,
    );
    assert_clean_success(&small);
    for args in [
        vec!["compare", "absent.png", "a.png"],
        vec!["compare", "junk.png", "a.png"],
        vec!["compare", "small.png", "a.png"],
        vec!["compare", "a.png", "a.png", "--rmse", "-1"],
        vec!["compare", "a.png", "a.png", "--fail-fraction", "2"],
    ] {
        let output = run_dvr(&args, &dir);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert_eq!(code(&output), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
    }
}

/// One line on stderr and exit 2, never a panic, naming `named`.

#[test]
fn scene_paths_that_are_not_small_regular_files_are_refused_unread() {
    let dir = scratch_dir("cli", "scene-files");
    // A device that never ends, a directory, and a FIFO nobody writes (reading would block).
    let fifo = dir.join("scene.fifo");
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo");
    assert!(made.success());
    let fifo = fifo.display().to_string();
    let dir_path = dir.display().to_string();
    for path in ["/dev/zero", dir_path.as_str(), fifo.as_str()] {
        let output = run_dvr(&["render", path, "-o", "out.png"], &dir);
        assert_refused(&output, path, "not a regular file");
    }
    // Over the limit: refused from its size, with the limit named.
    let big = dir.join("big.toml");
    let padding = "# padding\n".repeat((16 << 20) / 10 + 1);
    std::fs::write(&big, format!("{SCENE}{padding}")).expect("big scene");
    let output = run_dvr(&["render", "big.toml", "-o", "out.png"], &dir);
    assert_refused(&output, "big.toml", "16 MiB");
}

#[test]
fn unknown_environment_values_and_repeated_sweep_keys_are_errors() {
    let dir = scratch_dir("cli", "env-and-vary");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_dvr"))
        .args(["render", "scene.toml", "-o", "out.png"])
        .current_dir(&dir)
        .env("DVR_VALIDATION", "bogus")
        .output()
        .expect("run dvr");
    assert_refused(&output, "DVR_VALIDATION=bogus", "DVR_VALIDATION");
    assert!(!dir.join("out.png").exists());
    let output = run_dvr(
        &[
            "sweep",
            "scene.toml",
            "--vary",
            "step=0.01",
            "--vary",
            "step=0.02",
            "--out",
            "sweep",
        ],
        &dir,
    );
    assert_refused(&output, "--vary step twice", "given twice");
}

#[test]
fn closed_and_full_output_streams_end_quietly_not_in_a_panic() {
    use std::process::{Command, Stdio};
    let dir = scratch_dir("cli", "streams");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    let dvr = |args: &[&str]| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_dvr"));
        command
            .args(args)
            .current_dir(&dir)
            .env("DVR_VALIDATION", "required");
        command
    };
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full")
    };
    let bench = ["bench", "scene.toml", "--frames", "2", "--warmup", "0"];
    // `dvr bench S | head -0`: the reader is gone before the table is written.
    let mut child = dvr(&bench)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let output = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert_eq!(output.status.code(), Some(0), "closed pipe: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    // `dvr bench S > /dev/full`: an error, in one line.
    let output = dvr(&bench).stdout(full()).output().expect("run");
    assert_refused(&output, "stdout full", "cannot write to standard output");
    // stderr full: the render still succeeds, its lines dropped.
    let output = dvr(&["render", "scene.toml", "-o", "out.png"])
        .stderr(full())
        .output()
        .expect("run");
    assert_eq!(output.status.code(), Some(0));
    assert!(dir.join("out.png").is_file());
}

/// A setting the chosen method does not honour is never dropped without a word: `dvr render`,
/// `bench` and `sweep` each say so on stderr, and still render.
#[test]
fn settings_a_method_does_not_use_are_named_in_a_warning() {
    let dir = scratch_dir("cli", "unused-settings");
    let cases = [
        (
            SCENE.replace("[camera]", "classification = \"preintegrated\"\n\n[camera]")
                + "\n[shadow]\nlight_dir = [0.0, -1.0, 0.0]\n",
            &["--method", "slice3d"][..],
            "\"preintegrated\" is not built for half-angle slicing yet",
        ),
        (
            SCENE.replace("[camera]", "classified_format = \"rgba8\"\n\n[camera]"),
            &[],
            "used only with classification = \"pre\"",
        ),
        (
            SCENE.to_string(),
            &["--early-termination", "0.5"],
            "render.early_termination",
        ),
        // Given in the file, even at its default value.
        (
            SCENE.replace("[render]", "[render]\nearly_termination = 0.998"),
            &[],
            "render.early_termination",
        ),
        (
            SCENE.to_string(),
            &[
                "--empty-space-skipping",
                "false",
                "--method",
                "raycast-multipass",
            ],
            "render.empty_space_skipping",
        ),
        (
            SCENE.to_string(),
            &["--jitter", "true", "--method", "raycast-multipass"],
            "raycast-multipass does not jitter",
        ),
    ];
    for (index, (text, flags, says)) in cases.iter().enumerate() {
        let scene = format!("scene{index}.toml");
        std::fs::write(dir.join(&scene), text).expect("scene");
        let out = format!("out{index}.png");
        let commands: [Vec<&str>; 3] = [
            ["render", scene.as_str(), "-o", out.as_str()].to_vec(),
            ["bench", scene.as_str(), "--frames", "1", "--warmup", "0"].to_vec(),
            [
                "sweep",
                scene.as_str(),
                "--vary",
                "step=0.02",
                "--out",
                "sweep",
                "--frames",
                "1",
            ]
            .to_vec(),
        ];
        for mut args in commands {
            args.extend_from_slice(flags);
            let output = run_dvr(&args, &dir);
            let stderr = String::from_utf8_lossy(&output.stderr);
            assert!(output.status.success(), "{args:?}: {stderr}");
            assert!(
                stderr
                    .lines()
                    .any(|l| l.starts_with("dvr: warning: ") && l.contains(says)),
                "{args:?}: no warning that says {says:?}: {stderr}"
            );
        }
    }
}

/// `--report`: the render's settings, and what it built on the device in the resource
/// vocabulary (issue 16), the total the sum of the resources.
#[test]
fn render_report_lists_what_the_scene_built() {
    let dir = scratch_dir("cli", "report");
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    let output = run_dvr(
        &[
            "render",
            "scene.toml",
            "-o",
            "out.png",
            "--report",
            "out.json",
        ],
        &dir,
    );
    assert_clean_success(&output);
    let text = std::fs::read_to_string(dir.join("out.json")).expect("report");
    let json: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    assert_eq!(json["method"], "slice3d");
    let resources = json["resources"].as_array().expect("resources");
    let names: Vec<&str> = resources
        .iter()
        .filter_map(|r| r["name"].as_str())
        .collect();
    for name in ["volume", "transfer_table", "target", "uniforms"] {
        assert!(names.contains(&name), "{name} missing from {names:?}");
    }
    for name in [
        "gradient_volume",
        "light_buffer",
        "brick_grid",
        "classified_volume",
    ] {
        assert!(
            !names.contains(&name),
            "{name} built for a plain scene: {names:?}"
        );
    }
    let volume = resources.iter().find(|r| r["name"] == "volume").unwrap();
    assert_eq!(volume["kind"], "image");
    assert_eq!(volume["format"], "R32_SFLOAT");
    assert_eq!(volume["extent"], serde_json::json!([32, 32, 32]));
    let total: u64 = resources.iter().filter_map(|r| r["bytes"].as_u64()).sum();
    assert_eq!(json["total_bytes"].as_u64(), Some(total));
    assert!(!json["pipelines"].as_array().expect("pipelines").is_empty());
}

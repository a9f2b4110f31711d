//! The experiment harness's parts, in process: the sweep's error against an independent
//! computation, the course's table, the plots, the orbit and the presets. tests/bench.rs runs
//! `dvr bench` and `dvr sweep` themselves. No timing is asserted.

use std::path::{Path, PathBuf};

use dvr::headless::render_scene;
use dvr::model::{Method, Sampling};
use dvr::scene::Scene;
use glam::DVec3;

use super::harness::{orbit_camera, BenchOptions};
use super::plots;
use super::stats::{ImageError, Summary};
use super::sweep::{run_sweep, Axis, SweepOptions, SweepRow};
use super::sweep_preset;
use super::table::{self, format_table, run_table, TableOptions, PRESETS};

#[path = "../../../../tests/common/shared.rs"]
#[allow(dead_code)]
mod shared;
use shared::{bench_scene_text, with_context};

/// An empty directory for one test's files, removed when dropped.
fn scratch_dir() -> tempfile::TempDir {
    tempfile::tempdir().expect("scratch dir")
}

/// Writes the PNG `draw` makes (naming `path` in its errors) to `path`, as a sweep writes its
/// plots: whole or not at all.
fn write_plot(
    path: &Path,
    draw: impl FnOnce(&Path) -> dvr::Result<Vec<u8>>,
) -> dvr::Result<PathBuf> {
    let png = draw(path)?;
    dvr::output::file::write_file(path, dvr::output::file::FileFormat::Png, png)?;
    Ok(path.to_path_buf())
}

/// The sweep's error for one combination against one computed here: the GPU image from
/// `render_scene`, the reference at a quarter voxel, RMSE / max / PSNR over RGB by hand.
#[test]
fn sweep_error_matches_an_independent_computation() {
    let dir = scratch_dir();
    let dir = dir.path();
    with_context(|ctx| {
        let base = Scene::parse(&bench_scene_text(), dir, &dir.join("scene.toml")).expect("scene");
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
    let dir = scratch_dir();
    let dir = dir.path();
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
        let a = write_plot(&dir.join(format!("e{text}.png")), |path| {
            plots::error_vs_time_png(&refs, path, text)
        })
        .expect("error plot");
        let b = write_plot(&dir.join(format!("t{text}.png")), |path| {
            plots::time_vs_samples_png(&refs, path, text)
        })
        .expect("time plot");
        for path in [a, b] {
            assert!(image::open(&path).is_ok(), "{}", path.display());
        }
    }
    // An empty sweep still draws (empty) plots.
    write_plot(&dir.join("empty.png"), |path| {
        plots::error_vs_time_png(&[], path, false)
    })
    .expect("empty plot");
}

#[test]
fn orbit_turns_the_eye_about_the_target() {
    let scene =
        Scene::parse(&bench_scene_text(), Path::new("."), Path::new("scene.toml")).expect("scene");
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
    let sets = table::datasets(&options).expect("datasets");
    assert!(sets.len() >= 3);
    for (name, scene) in sets {
        let file = Scene::load(&dir.join(format!("{name}.toml"))).expect("scene file");
        assert_eq!(file.volume, scene.volume, "{name}");
        assert_eq!(file.transfer, scene.transfer, "{name}");
        assert_eq!(file.camera, scene.camera, "{name}");
        assert_eq!(file.render, scene.render, "{name}");
    }
}

/// `--preset accumulation`: slices 2 to 8192 in powers of two, every framebuffer format, both
/// orders; an unknown preset is refused by name.
#[test]
fn the_accumulation_preset_spans_the_slice_counts_and_formats() {
    let axes = sweep_preset("accumulation").expect("preset");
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
    let refused = sweep_preset("everything").expect_err("unknown preset");
    assert!(refused.to_string().contains("accumulation"), "{refused}");
}

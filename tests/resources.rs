//! Nothing leaks per frame: every resource a frame creates is reused or released, so memory
//! stays flat however long a renderer runs (an embedded viewer runs for hours).
//!
//! - In process, 300 frames of every method and compositing mode, through the library's
//!   scene renderer (orbiting as `dvr bench --orbit 1` does) and through a host engine's
//!   frames in flight (examples/host.rs): the allocator holds exactly the same allocations
//!   after the last frame as after the first.
//! - Spawned `dvr bench` with the validation layer off (it keeps its own bookkeeping, and the
//!   tests share one process): the peak resident set (`VmHWM`) after 300 frames is within
//!   2 MiB of that after 20, and the resident set after the last of 300 frames within 2 MiB
//!   of that after the first. Lavapipe 22.3 once grew by about 1 MB per ray-cast frame here,
//!   recompiling shaders whose branches tested a uniform alone (docs/PERFORMANCE.md).

mod common;

use std::path::Path;

use common::{scratch_dir, with_context};
use dvr::headless::scene_renderer::SceneRenderer;
use dvr::scene::Scene;
use dvr::vulkan::Context;

/// Frames each in-process run renders, and the frame counts the spawned runs compare.
const FRAMES: u32 = 300;
const FEW_FRAMES: u32 = 20;
/// How much resident memory may move without a leak (allocator arenas, lazily mapped pages).
const RESIDENT_SLACK_KIB: i64 = 2048;

const VOLUME: &str = r#"
[volume]
synthetic = "marschner-lobb"
size = [24, 24, 24]

[transfer]
points = [[0.0, 0,0,0, 0.0], [0.45, 0.2,0.4,0.9, 0.0], [0.5, 1.0,0.6,0.2, 0.08], [1.0, 1,1,1, 0.1]]

[camera]
eye = [1.4, 0.9, 1.8]
width = 32
height = 24
"#;

const OPAQUE: &str = r#"
[[opaque]]
corners = [[-0.8, -0.2, 0.0], [0.8, -0.2, 0.0], [0.8, 0.2, 0.0], [-0.8, 0.2, 0.0]]
color = [0.1, 0.8, 0.2]
"#;

/// A case: its name and its scene's text.
fn case(method: &str, compositing: &str, extra: &str) -> (String, String) {
    let name = format!(
        "{method}-{compositing}{}",
        if extra.is_empty() { "" } else { "-more" }
    );
    let text = format!(
        "{VOLUME}\n[render]\nmethod = \"{method}\"\ncompositing = \"{compositing}\"\n\
         step = 0.03125\njitter = true\n{extra}"
    );
    (name, text)
}

/// `case` classified as `kind` (`pre`, `preintegrated`), named for it.
fn classified((name, text): (String, String), kind: &str) -> (String, String) {
    let key = format!("[transfer]\nclassification = \"{kind}\"\n");
    (
        format!("{name}-{kind}"),
        text.replacen("[transfer]\n", &key, 1),
    )
}

/// Every method and compositing mode, and the options that build more per frame: shading
/// with either gradient, skipping, opaque quads, shadows.
fn cases() -> Vec<(String, String)> {
    let shaded = "[shading]\ngradients = \"precomputed\"\n";
    let mut cases = Vec::new();
    for compositing in ["under", "over", "mip", "minip", "xray"] {
        cases.push(case("slice3d", compositing, ""));
        cases.push(case("raycast", compositing, ""));
    }
    for compositing in ["under", "over", "xray"] {
        cases.push(case("raycast-multipass", compositing, ""));
    }
    let skipping = format!("empty_space_skipping = true\n{shaded}{OPAQUE}");
    cases.push(case("raycast", "under", &skipping));
    cases.push(case(
        "raycast-multipass",
        "under",
        &format!("{shaded}{OPAQUE}"),
    ));
    cases.push(case("slice3d", "under", &format!("[shading]\n{OPAQUE}")));
    cases.push(case("halfangle", "under", SHADOW));
    cases.push(case("slice2d", "over", &format!("[shading]\n{OPAQUE}")));
    cases.push(case("slice2d", "mip", ""));
    // The classified volume and the pre-integration table.
    for method in ["slice3d", "slice2d", "raycast", "raycast-multipass"] {
        for kind in ["pre", "preintegrated"] {
            cases.push(classified(case(method, "under", ""), kind));
        }
    }
    cases
}

const SHADOW: &str = r#"
[shading]

[shadow]
light_dir = [1.0, -1.0, -0.5]
"#;

fn write_scene(dir: &Path, (name, text): &(String, String)) -> std::path::PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, text).expect("scene");
    path
}

/// What `ctx`'s allocator holds: bytes handed out, live allocations, device-memory blocks.
fn allocator_use(ctx: &Context) -> (u64, usize, usize) {
    let allocator = ctx.allocator().lock().expect("allocator");
    let report = allocator.generate_report();
    (
        report.total_allocated_bytes,
        report.allocations.len(),
        report.blocks.len(),
    )
}

#[test]
fn three_hundred_frames_of_every_method_leave_the_allocator_as_the_first() {
    let dir = scratch_dir("resources", "allocator");
    with_context(|ctx| {
        for case in cases() {
            let scene = Scene::load(&write_scene(&dir, &case)).expect("scene");
            let volume = scene.load_volume().expect("volume");
            let mut renderer = SceneRenderer::new(ctx, &scene, &volume).expect("renderer");
            // As `dvr bench --orbit 1` renders: the camera turned a degree more each frame.
            let mut first = None;
            for k in 0..FRAMES {
                let camera = scene.camera.orbited(f64::from(k));
                renderer.render(&camera).expect("frame");
                first = first.or_else(|| Some(allocator_use(ctx)));
            }
            assert_eq!(
                first,
                Some(allocator_use(ctx)),
                "{}: the allocator's (bytes, allocations, blocks) after frame 1 and after frame {FRAMES}",
                case.0
            );
        }
    });
}

#[path = "../examples/host.rs"]
#[allow(dead_code)]
mod host;

#[test]
fn a_host_engines_frames_in_flight_leave_its_allocator_as_the_first() {
    let dir = scratch_dir("resources", "embedded");
    let opaque = format!("[shading]\n{OPAQUE}");
    for case in [
        case("slice3d", "under", &opaque),
        case("slice3d", "mip", &opaque),
        case(
            "raycast",
            "under",
            &format!("empty_space_skipping = true\n{opaque}"),
        ),
        case("raycast", "minip", &opaque),
        case("raycast-multipass", "xray", &opaque),
        case("halfangle", "under", SHADOW),
        classified(case("raycast", "under", &opaque), "pre"),
        classified(case("slice3d", "under", &opaque), "preintegrated"),
        classified(case("slice2d", "under", &opaque), "pre"),
    ] {
        let output = host::run(
            &write_scene(&dir, &case),
            &host::RunOptions {
                frames: FRAMES as usize,
                tf_every: Some(50),
                ..Default::default()
            },
        )
        .unwrap_or_else(|e| panic!("{}: the example host renders: {e}", case.0));
        assert_eq!(output.validation_errors, 0, "{}: validation errors", case.0);
        let samples: Vec<(u64, usize)> = output
            .memory
            .iter()
            .map(|m| (m.allocated_bytes, m.blocks))
            .collect();
        assert_eq!(samples.len(), FRAMES as usize / 100, "{}", case.0);
        assert!(
            samples.windows(2).all(|w| w[0] == w[1]),
            "{}: the host allocator's (bytes, blocks) after every 100 frames: {samples:?}",
            case.0
        );
    }
}

/// `dvr bench --json` of `scene` for `frames`, with the validation layer off: the memory
/// object of its last line.
#[cfg(feature = "cli")]
fn bench_memory(scene: &Path, frames: u32) -> serde_json::Value {
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_dvr"))
        .args(["bench", &scene.to_string_lossy(), "--json", "--warmup", "0"])
        .args(["--frames", &frames.to_string()])
        .env("DVR_VALIDATION", "0")
        .output()
        .expect("run dvr");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "dvr bench failed: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let line = stdout.lines().last().expect("a JSON line");
    let json: serde_json::Value = serde_json::from_str(line).expect("JSON");
    json["memory"].clone()
}

/// How `dvr bench` of `scene` grew: the peak resident KiB at 300 frames over that at 20, and
/// the resident KiB after the last of 300 frames over that after the first.
#[cfg(feature = "cli")]
fn resident_growth(scene: &Path) -> (i64, i64) {
    let kib = |m: &serde_json::Value, key: &str| m[key].as_i64().expect("resident KiB");
    let few = bench_memory(scene, FEW_FRAMES);
    let many = bench_memory(scene, FRAMES);
    (
        kib(&many, "peak_resident_kib") - kib(&few, "peak_resident_kib"),
        kib(&many["last"], "resident_kib") - kib(&many["first"], "resident_kib"),
    )
}

#[cfg(all(feature = "cli", target_os = "linux"))]
#[test]
fn a_spawned_bench_of_every_method_keeps_its_resident_set_flat() {
    let dir = scratch_dir("resources", "resident");
    let opaque = format!("[shading]\ngradients = \"precomputed\"\n{OPAQUE}");
    for case in [
        case("slice3d", "under", &opaque),
        case("halfangle", "under", SHADOW),
        case("raycast", "under", &opaque),
        case("raycast", "mip", ""),
        case("raycast-multipass", "xray", &opaque),
    ] {
        let scene = write_scene(&dir, &case);
        // Start-up (shader compilation on the driver's threads) can peak a few MiB higher
        // in one run than another; a leak grows in every run, so one retry tells them apart.
        let flat =
            |(peak, trend): (i64, i64)| peak <= RESIDENT_SLACK_KIB && trend <= RESIDENT_SLACK_KIB;
        let first = resident_growth(&scene);
        if !flat(first) {
            let second = resident_growth(&scene);
            assert!(
                flat(second),
                "{}: (peak growth, trend) in KiB from {FEW_FRAMES} to {FRAMES} frames, \
                 twice: {first:?}, {second:?} (at most {RESIDENT_SLACK_KIB} each)",
                case.0
            );
        }
    }
}

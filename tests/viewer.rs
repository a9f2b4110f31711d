//! `dvr view` in a real window under Xvfb, with lavapipe's WSI: its screenshot (the swapchain
//! image, read back and decoded) is what `dvr render` writes of the same scene and size, it
//! survives resizes with flat memory, and without a display it refuses in one line.
//!
//! The bound: the window's 8-bit sRGB swapchain stores each channel to within half an sRGB
//! step (at most 1.14/255 in linear terms, near 1), and both PNGs round to 1/255, so a channel
//! may differ by up to about 2.2/255: 3/255 per channel on every pixel, and the RMSE within
//! 1/255 as issue 15 asks.

mod common;

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

use common::{assert_refused, run_dvr, scratch_dir, SPHERE_SCENE};
use dvr::testing::{check_images, load_image, CompareBounds, FailBudget};

/// A private X server for one test, on a display number it chose itself (`-displayfd`), so
/// tests running in parallel never race for one.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start() -> Self {
        let mut child = Command::new("Xvfb")
            .args([
                "-displayfd",
                "1",
                "-screen",
                "0",
                "1024x768x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("Xvfb (Debian's xvfb; .ci/setup.sh installs it)");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout"))
            .read_line(&mut line)
            .expect("Xvfb's display number");
        let number = line.trim();
        assert!(!number.is_empty(), "Xvfb did not start");
        Self {
            child,
            display: format!(":{number}"),
        }
    }

    /// `dvr ARGS` in `dir` on this display, with the validation layer required.
    fn dvr(&self, args: &[&str], dir: &Path) -> Output {
        Command::new(env!("CARGO_BIN_EXE_dvr"))
            .args(args)
            .current_dir(dir)
            .env("DISPLAY", &self.display)
            .env_remove("WAYLAND_DISPLAY")
            .env_remove("WAYLAND_SOCKET")
            .env("DVR_VALIDATION", "required")
            .env(
                "XDG_RUNTIME_DIR",
                std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| dir.into()),
            )
            .output()
            .expect("run dvr view")
    }
}

impl Xvfb {
    /// `dvr view SCENE --screenshot SHOT` and `extra` flags.
    fn screenshot(&self, scene: &Path, shot: &Path, extra: &[&str], dir: &Path) -> Output {
        let mut args = vec![
            "view",
            scene.to_str().unwrap(),
            "--screenshot",
            shot.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        self.dvr(&args, dir)
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn assert_succeeded(output: &Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    assert!(output.status.success(), "{what} failed: {stderr}");
    assert!(
        !stderr.contains("[vulkan error"),
        "{what}: validation errors: {stderr}"
    );
    stderr
}

fn bounds() -> CompareBounds {
    CompareBounds {
        threshold: [3.0 / 255.0; 4],
        failing: FailBudget::Count(0),
        rmse: Some(1.0 / 255.0),
        alpha: false,
    }
}

/// `dvr render` of `scene` (with `flags`) in `dir`, then the comparison of `screenshot` with it.
fn assert_matches_render(scene: &Path, flags: &[&str], screenshot: &Path, dir: &Path) {
    let name = screenshot
        .file_stem()
        .unwrap()
        .to_string_lossy()
        .into_owned();
    let rendered = dir.join(format!("{name}-render.png"));
    let mut args = vec!["render", scene.to_str().unwrap(), "-o"];
    args.push(rendered.to_str().unwrap());
    args.extend_from_slice(flags);
    assert_succeeded(&run_dvr(&args, dir), "dvr render");
    let actual = load_image(screenshot).expect("screenshot").image;
    let expected = load_image(&rendered).expect("render").image;
    let comparison = check_images(&name, &actual, &expected, &bounds(), dir)
        .unwrap_or_else(|e| panic!("{name}: {e}"));
    println!("{name}: {}", comparison.summary());
}

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("examples/scenes")
        .join(name)
}

/// Slicing, ray casting, half-angle shadows and a scene with opaque quads and a depth buffer,
/// each in the window's own format, against `dvr render`.
#[test]
fn the_screenshot_is_what_dvr_render_writes() {
    let x = Xvfb::start();
    let dir = scratch_dir("viewer", "screenshots");
    std::fs::write(dir.join("sphere.toml"), SPHERE_SCENE).expect("scene");
    let scenes = [
        dir.join("sphere.toml"),
        example("raycast.toml"),
        example("shadows.toml"),
        example("embed.toml"),
    ];
    for scene in &scenes {
        let stem = scene.file_stem().unwrap().to_string_lossy().into_owned();
        let shot = dir.join(format!("{stem}-view.png"));
        let output = x.screenshot(scene, &shot, &["--frames", "3"], &dir);
        let stderr = assert_succeeded(&output, "dvr view");
        println!("{stem}: {}", stderr.lines().next().unwrap_or(""));
        assert_matches_render(scene, &[], &shot, &dir);
    }
    // A screenshot at a symbolic link replaces the link, never its target.
    let sentinel = dir.join("sentinel.png");
    std::fs::write(&sentinel, b"sentinel").expect("sentinel");
    let link = dir.join("linked-view.png");
    std::os::unix::fs::symlink(&sentinel, &link).expect("link");
    let output = x.screenshot(&scenes[0], &link, &["--frames", "1"], &dir);
    assert_succeeded(&output, "dvr view --screenshot at a link");
    assert_eq!(std::fs::read(&sentinel).expect("sentinel"), b"sentinel");
    assert!(std::fs::symlink_metadata(&link).expect("shot").is_file());
    assert_matches_render(&scenes[0], &[], &link, &dir);
}

/// Two resizes in 200 frames: no failure, resident memory flat once the last size is in
/// place (over frames 100 to 200), and the screenshot at the final size.
#[test]
fn resizing_keeps_memory_flat_and_screenshots_the_final_size() {
    let x = Xvfb::start();
    let dir = scratch_dir("viewer", "resize");
    let scene = example("embed.toml");
    let shot = dir.join("resized.png");
    let flags = [
        "--frames",
        "200",
        "--resize-at",
        "40:200x150",
        "--resize-at",
        "90:96x64",
        "--stats",
    ];
    let output = x.screenshot(&scene, &shot, &flags, &dir);
    let stderr = assert_succeeded(&output, "dvr view --resize-at");
    print!("{stderr}");
    let resident: Vec<(u64, u64)> = stderr
        .lines()
        .filter_map(|line| {
            let frame = line.strip_prefix("dvr view: frame ")?.split(' ').next()?;
            let kib = line.rsplit_once("rss ")?.1.strip_suffix(" KiB")?;
            Some((frame.parse().ok()?, kib.parse().ok()?))
        })
        .collect();
    let after: Vec<u64> = resident
        .iter()
        .filter(|(frame, _)| *frame >= 100)
        .map(|&(_, kib)| kib)
        .collect();
    assert!(after.len() >= 3, "--stats lines: {resident:?}");
    let growth = after.iter().max().unwrap() - after.iter().min().unwrap();
    assert!(
        growth <= 1024,
        "resident memory grew by {growth} KiB over 100 frames: {resident:?}"
    );
    let image = load_image(&shot).expect("screenshot").image;
    assert_eq!((image.width, image.height), (96, 64));
    assert_matches_render(&scene, &["--width", "96", "--height", "64"], &shot, &dir);
}

/// No display: exit 2, one line that says so; bad flags likewise.
#[test]
fn without_a_display_the_viewer_refuses_in_one_line() {
    let dir = scratch_dir("viewer", "no-display");
    std::fs::write(dir.join("sphere.toml"), SPHERE_SCENE).expect("scene");
    let output = Command::new(env!("CARGO_BIN_EXE_dvr"))
        .args(["view", "sphere.toml"])
        .current_dir(&dir)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("WAYLAND_SOCKET")
        .output()
        .expect("run dvr view");
    assert_refused(&output, "no display", "cannot open a display");
    for (flags, says) in [
        (&["--resize-at", "5:0x10"][..], "FRAME:WIDTHxHEIGHT"),
        (&["--frames", "0"][..], "--frames must be at least 1"),
        (
            &["--frames", "4", "--resize-at", "4:64x64"][..],
            "comes after the last",
        ),
        (&["--present", "sometimes"][..], "sometimes"),
    ] {
        let mut args = vec!["view", "sphere.toml"];
        args.extend_from_slice(flags);
        assert_refused(&run_dvr(&args, &dir), &format!("{flags:?}"), says);
    }
}

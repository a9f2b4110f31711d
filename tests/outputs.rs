//! Nothing lost: `dvr render`'s outputs are checked before any work and written whole or not
//! at all. Every refusal and failure is exit 2 with one line; none leaves a file behind or
//! touches an earlier file at the path. Write errors are forced as a user's disk would cause
//! them, as root and without a special filesystem (`common::WriteFault`).

mod common;
mod volume_files;

use std::path::Path;
use std::process::Output;

use common::{assert_refused, leftover_temporaries, run_dvr, scratch_dir};
use dvr::volume::raw::SampleType;

use common::SPHERE_SCENE as SCENE;

/// What an earlier run left at a destination, which a failed run must keep.
const EARLIER: &[u8] = b"an earlier file";

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

/// `SCENE` reading the volume file `name` instead of its synthetic sphere, as `scene.toml`
/// in `dir`; returns its text.
fn scene_reading(dir: &Path, name: &str) -> String {
    let scene = SCENE.replace(
        "synthetic = \"sphere\"\nsize = [32, 32, 32]",
        &format!("path = \"{name}\""),
    );
    assert_ne!(scene, SCENE);
    std::fs::write(dir.join("scene.toml"), &scene).expect("scene");
    scene
}

fn setup(name: &str) -> std::path::PathBuf {
    let dir = scratch_dir("outputs", name);
    std::fs::write(dir.join("scene.toml"), SCENE).expect("scene");
    dir
}

#[test]
fn an_existing_destination_that_is_not_a_regular_file_is_refused_before_rendering() {
    let dir = setup("not-regular");
    let made = std::process::Command::new("mkfifo")
        .arg(dir.join("fifo.png"))
        .status()
        .expect("mkfifo");
    assert!(made.success());
    std::fs::create_dir(dir.join("folder.png")).expect("folder");
    for (destination, kind) in [
        ("/dev/full", "a device"),
        ("fifo.png", "a FIFO"),
        ("folder.png", "a directory"),
    ] {
        let output = run_dvr(&["render", "scene.toml", "-o", destination], &dir);
        assert_refused(&output, destination, &format!("exists and is {kind}"));
    }
    assert!(leftover_temporaries(&dir).is_empty());
}

#[test]
fn output_paths_are_checked_before_the_volume_is_read() {
    let dir = setup("checked-first");
    // A NIfTI header whose data is missing: reading it would fail, so any error but the
    // output's shows the volume was read first.
    let header_only = volume_files::Nifti::new(&[4, 4, 4], SampleType::U8).header();
    std::fs::write(dir.join("volume.nii"), header_only).expect("volume");
    let scene = scene_reading(&dir, "volume.nii");
    std::fs::write(dir.join("kept.png"), EARLIER).expect("earlier");
    let cases: [(&[&str], &str); 9] = [
        (
            &["-o", "missing/out.png"],
            "its directory missing cannot be used",
        ),
        (
            &["-o", "scene.toml/out.png"],
            "scene.toml is not a directory",
        ),
        (&["-o", "scene.toml"], "is an input of this command"),
        (&["-o", "volume.nii"], "is an input of this command"),
        (
            &["-o", "kept.png", "--exr", "./kept.png"],
            "is also the PNG output",
        ),
        (&["-o", "out.jpg"], "a PNG file is named .png"),
        (&["-o", "out"], "a PNG file is named .png"),
        (
            &["-o", "kept.png", "--exr", "out.png"],
            "an EXR file is named .exr",
        ),
        (
            &["-o", "kept.png", "--exr", "missing/out.exr"],
            "cannot be used",
        ),
    ];
    for (flags, says) in cases {
        let args: Vec<&str> = ["render", "scene.toml"]
            .iter()
            .chain(flags)
            .copied()
            .collect();
        let output = run_dvr(&args, &dir);
        assert_refused(&output, &flags.join(" "), says);
    }
    assert_eq!(std::fs::read(dir.join("kept.png")).expect("kept"), EARLIER);
    assert_eq!(
        std::fs::read_to_string(dir.join("scene.toml")).expect("scene"),
        scene
    );
    assert!(leftover_temporaries(&dir).is_empty());
    // With good outputs the volume is read, and its own error is the one reported.
    let output = run_dvr(&["render", "scene.toml", "-o", "out.png"], &dir);
    assert_refused(&output, "good outputs", "volume.nii");
    assert!(!dir.join("out.png").exists());
}

#[cfg(unix)]
#[test]
fn a_failed_write_exits_2_and_keeps_the_earlier_files() {
    use common::{run_dvr_with_fault, WriteFault};
    let dir = setup("failed-write");
    let both = [
        "render",
        "scene.toml",
        "-o",
        "fresh.png",
        "--exr",
        "fresh.exr",
    ];
    let output = run_dvr(&both, &dir);
    assert!(output.status.success(), "{}", stderr(&output));
    let png_bytes = std::fs::metadata(dir.join("fresh.png")).expect("png").len();
    let exr_bytes = std::fs::metadata(dir.join("fresh.exr")).expect("exr").len();
    assert!(
        png_bytes < exr_bytes,
        "PNG {png_bytes} B, EXR {exr_bytes} B"
    );
    for name in ["a.png", "a.exr"] {
        std::fs::write(dir.join(name), EARLIER).expect("earlier");
    }
    let cases = [
        // Neither fits: the PNG's write fails.
        (png_bytes / 2, "a.png: cannot write the PNG file"),
        // The PNG fits, the EXR does not: neither may replace its earlier file.
        (png_bytes + 1, "a.exr: cannot write the EXR file"),
    ];
    for (limit, says) in cases {
        let args = ["render", "scene.toml", "-o", "a.png", "--exr", "a.exr"];
        let output = run_dvr_with_fault(&args, &dir, WriteFault::FileSizeLimit(limit));
        assert_refused(&output, &format!("a {limit}-byte file size limit"), says);
        assert!(
            stderr(&output).contains("File too large"),
            "{}",
            stderr(&output)
        );
        for name in ["a.png", "a.exr"] {
            assert_eq!(
                std::fs::read(dir.join(name)).expect(name),
                EARLIER,
                "{name}"
            );
        }
        assert!(
            leftover_temporaries(&dir).is_empty(),
            "{:?}",
            leftover_temporaries(&dir)
        );
    }
    let output = run_dvr_with_fault(
        &["render", "scene.toml", "-o", "new.png"],
        &dir,
        WriteFault::FileSizeLimit(png_bytes / 2),
    );
    assert_refused(
        &output,
        "a new file over the limit",
        "cannot write the PNG file",
    );
    assert!(!dir.join("new.png").exists());
    assert!(leftover_temporaries(&dir).is_empty());
}

#[cfg(unix)]
#[test]
fn a_png_to_standard_output_is_the_file_and_a_full_stdout_is_an_error() {
    use common::{run_dvr_with_fault, WriteFault};
    let dir = setup("stdout");
    let output = run_dvr(&["render", "scene.toml", "-o", "file.png"], &dir);
    assert!(output.status.success(), "{}", stderr(&output));
    let piped = run_dvr(&["render", "scene.toml", "-o", "-"], &dir);
    assert!(piped.status.success(), "{}", stderr(&piped));
    let file = std::fs::read(dir.join("file.png")).expect("file");
    assert!(piped.stdout == file, "stdout holds the PNG the file holds");
    assert!(
        stderr(&piped).contains("-> standard output"),
        "{}",
        stderr(&piped)
    );
    let full = run_dvr_with_fault(
        &["render", "scene.toml", "-o", "-"],
        &dir,
        WriteFault::FullStdout,
    );
    assert_refused(
        &full,
        "-o - into /dev/full",
        "cannot write to standard output",
    );
    let twice = run_dvr(&["render", "scene.toml", "-o", "-", "--exr", "-"], &dir);
    assert_refused(
        &twice,
        "-o - --exr -",
        "only one output can go to standard output",
    );
    assert!(leftover_temporaries(&dir).is_empty());
}

#[test]
fn a_volume_the_device_cannot_hold_is_refused_from_its_header_unread() {
    let dir = setup("too-big");
    // 30000^3 u8 voxels (27 TB) beyond any device's maxImageDimension3D, so kept as bricks,
    // whose page table alone (938³ bricks) no device's memory holds beside a pool of a few,
    // and no data: a reader would fail on the missing data, the header check refuses first.
    let header_only = volume_files::Nifti::new(&[30000, 30000, 30000], SampleType::U8).header();
    std::fs::write(dir.join("huge.nii"), header_only).expect("volume");
    scene_reading(&dir, "huge.nii");
    for command in [
        &["render", "scene.toml", "-o", "out.png"][..],
        &["bench", "scene.toml", "--frames", "1"],
    ] {
        let output = run_dvr(command, &dir);
        assert_refused(
            &output,
            command[0],
            "a pool of 8 bricks of 36³ voxels beside the scene (page_table ",
        );
    }
    assert!(!Path::new(&dir.join("out.png")).exists());
}

#[test]
fn a_device_name_that_matches_no_device_is_one_line() {
    let dir = setup("no-device");
    let output = std::process::Command::new(env!("CARGO_BIN_EXE_dvr"))
        .args(["render", "scene.toml", "-o", "out.png"])
        .current_dir(&dir)
        .env("DVR_DEVICE", "no such device anywhere")
        .output()
        .expect("run dvr");
    assert_refused(&output, "DVR_DEVICE", "does not match DVR_DEVICE");
    assert!(!dir.join("out.png").exists());
    assert!(leftover_temporaries(&dir).is_empty());
}

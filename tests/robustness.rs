//! What a hostile or careless user does, per command that reads or writes: outputs that are
//! symbolic links (never written through), inputs that are FIFOs or devices (refused in one
//! line, never blocked on), signals mid-run (no temporary file left; stale ones of dead runs
//! swept), two sweeps into one directory (the second refused), a sweep that fails while
//! writing (the old result set kept whole), data f32 cannot hold (kept, not collapsed), and
//! the messages of bad values (short numbers, the right reason).

mod common;
mod volume_files;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use common::{
    assert_refused, dvr_command, leftover_temporaries, run_dvr, run_dvr_with_fault, scratch_dir,
    sphere_scene_text, WriteFault,
};
use dvr::volume::raw::SampleType;
use volume_files::{encode, sidecar, Nifti};

/// A small, quick scene: a 16³ sphere cast at 24x24.
fn scene() -> String {
    sphere_scene_text(
        16,
        [24, 24],
        "method = \"raycast\"\nstep = 0.02\nframebuffer = \"rgba32f\"",
        "",
    )
}

/// The sphere's `[volume]` lines, which a scene reading a file replaces.
const SYNTHETIC: &str = "synthetic = \"sphere\"\nsize = [16, 16, 16]";

/// The scene's step, which a tolerance would otherwise choose.
const STEP: &str = "step = 0.02\n";

const SENTINEL: &[u8] = b"a file a link points at, which no output may touch";

fn setup(name: &str) -> PathBuf {
    let dir = scratch_dir("robustness", name);
    std::fs::write(dir.join("scene.toml"), scene()).expect("scene");
    dir
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn assert_success(output: &Output, what: &str) {
    assert_eq!(output.status.code(), Some(0), "{what}: {}", stderr(output));
}

/// `link` made a symbolic link to a new sentinel file beside it; returns the sentinel.
fn link_to_sentinel(link: &Path) -> PathBuf {
    let name = link.file_name().and_then(|n| n.to_str()).expect("name");
    let sentinel = link.with_file_name(format!("sentinel-{name}"));
    std::fs::write(&sentinel, SENTINEL).expect("sentinel");
    std::os::unix::fs::symlink(&sentinel, link).expect("link");
    sentinel
}

/// The sentinel is as it was, and the link became a regular file that starts with `magic`.
fn assert_link_replaced(link: &Path, sentinel: &Path, magic: &[u8]) {
    assert_eq!(
        std::fs::read(sentinel).expect("sentinel"),
        SENTINEL,
        "{} was written through its link",
        sentinel.display()
    );
    let meta = std::fs::symlink_metadata(link).expect("output");
    assert!(
        meta.is_file(),
        "{}: the link itself is replaced",
        link.display()
    );
    let bytes = std::fs::read(link).expect("output");
    assert!(
        bytes.starts_with(magic),
        "{}: {:?}",
        link.display(),
        &bytes[..8]
    );
}

const PNG: &[u8] = b"\x89PNG";
const EXR: &[u8] = b"\x76\x2f\x31\x01";

#[test]
fn no_writer_writes_through_a_symbolic_link() {
    let dir = setup("links");
    // render: the PNG, the EXR and the report.
    let outputs = [("out.png", PNG), ("out.exr", EXR), ("out.json", b"{")];
    let sentinels: Vec<PathBuf> = outputs
        .iter()
        .map(|(name, _)| link_to_sentinel(&dir.join(name)))
        .collect();
    let output = run_dvr(
        &[
            "render",
            "scene.toml",
            "-o",
            "out.png",
            "--exr",
            "out.exr",
            "--report",
            "out.json",
        ],
        &dir,
    );
    assert_success(&output, "render through links");
    for ((name, magic), sentinel) in outputs.iter().zip(&sentinels) {
        assert_link_replaced(&dir.join(name), sentinel, magic);
    }
    // compare's difference image.
    let diff = dir.join("diff.png");
    let sentinel = link_to_sentinel(&diff);
    let output = run_dvr(
        &["compare", "out.png", "out.png", "--diff", "diff.png"],
        &dir,
    );
    assert_success(&output, "compare --diff through a link");
    assert_link_replaced(&diff, &sentinel, PNG);
    // bench's EXR.
    let bench_exr = dir.join("bench.exr");
    let sentinel = link_to_sentinel(&bench_exr);
    let output = run_dvr(
        &[
            "bench",
            "scene.toml",
            "--frames",
            "1",
            "--warmup",
            "0",
            "--exr",
            "bench.exr",
        ],
        &dir,
    );
    assert_success(&output, "bench --exr through a link");
    assert_link_replaced(&bench_exr, &sentinel, EXR);
    // sweep's result set and its running rows.
    let out = dir.join("sweep");
    std::fs::create_dir(&out).expect("sweep dir");
    let results = [
        ("results.csv", b"index".as_slice()),
        ("results.json", b"{"),
        ("error_vs_time.png", PNG),
        ("time_vs_samples.png", PNG),
    ];
    let sentinels: Vec<PathBuf> = results
        .iter()
        .map(|(name, _)| link_to_sentinel(&out.join(name)))
        .collect();
    let partial = link_to_sentinel(&out.join("results.partial.csv"));
    let output = run_dvr(
        &[
            "sweep",
            "scene.toml",
            "--vary",
            "step=0.02,0.04",
            "--out",
            "sweep",
            "--frames",
            "1",
            "--warmup",
            "0",
        ],
        &dir,
    );
    assert_success(&output, "sweep through links");
    for ((name, magic), sentinel) in results.iter().zip(&sentinels) {
        assert_link_replaced(&out.join(name), sentinel, magic);
    }
    assert_eq!(std::fs::read(&partial).expect("sentinel"), SENTINEL);
    assert!(
        !out.join("results.partial.csv").exists(),
        "removed when done"
    );
    // The tolerance's calibration cache: an entry that is a link (to what is no entry) is
    // recalibrated and replaced, its target untouched.
    let cache = dir.join("cache");
    std::fs::write(dir.join("calibrated.toml"), scene().replace(STEP, "")).expect("scene");
    let calibrate = |what: &str| {
        let output = dvr_command(
            &[
                "render",
                "calibrated.toml",
                "-o",
                "tol.png",
                "--tolerance",
                "0.01",
            ],
            &dir,
        )
        .env("DVR_CACHE_DIR", &cache)
        .output()
        .expect("run dvr");
        assert_success(&output, what);
    };
    calibrate("first calibration");
    let entries: Vec<PathBuf> = std::fs::read_dir(&cache)
        .expect("cache")
        .map(|e| e.expect("entry").path())
        .collect();
    assert_eq!(entries.len(), 1, "{entries:?}");
    std::fs::remove_file(&entries[0]).expect("remove entry");
    let sentinel = link_to_sentinel(&entries[0]);
    calibrate("calibration over a link");
    assert_link_replaced(&entries[0], &sentinel, b"key");
    assert!(leftover_temporaries(&dir).is_empty());
    assert!(leftover_temporaries(&out).is_empty());
}

/// Runs `dvr ARGS` in `dir`, killing it (and failing) if it runs longer than `limit`: a read
/// that blocks must fail the test, not hang the suite.
fn run_dvr_within(args: &[&str], dir: &Path, limit: Duration) -> Output {
    let mut child = dvr_command(args, dir)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn dvr");
    let started = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("dvr {args:?} blocked for {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

#[test]
fn reading_commands_refuse_fifos_and_devices_without_blocking() {
    let dir = setup("fifos");
    let made = Command::new("mkfifo")
        .arg(dir.join("f.png"))
        .arg(dir.join("v.nrrd"))
        .status()
        .expect("mkfifo");
    assert!(made.success());
    std::os::unix::fs::symlink("/dev/zero", dir.join("zero.nrrd")).expect("link");
    let output = run_dvr(&["render", "scene.toml", "-o", "g.png"], &dir);
    assert_success(&output, "an image to compare with");
    let limit = Duration::from_secs(60);
    let cases: [(&[&str], &str); 6] = [
        (&["compare", "f.png", "g.png"], "it is a FIFO"),
        (&["compare", "g.png", "f.png"], "it is a FIFO"),
        (&["compare", "/dev/zero", "g.png"], "it is a device"),
        (&["info", "v.nrrd"], "it is a FIFO"),
        (&["info", "zero.nrrd"], "it is a device"),
        (&["render", "v.nrrd", "-o", "x.png"], "it is a FIFO"),
    ];
    for (args, says) in cases {
        let output = run_dvr_within(args, &dir, limit);
        assert_refused(&output, &args.join(" "), says);
    }
    // A scene whose volume is a FIFO.
    let scene = scene().replace(SYNTHETIC, "path = \"v.nrrd\"");
    std::fs::write(dir.join("fifo-volume.toml"), scene).expect("scene");
    let output = run_dvr_within(&["render", "fifo-volume.toml", "-o", "x.png"], &dir, limit);
    assert_refused(&output, "a FIFO volume", "it is a FIFO");
    assert!(!dir.join("x.png").exists());
}

/// The PIDs above Linux's largest `pid_max` (2^22) never run.
const DEAD_PID: u32 = (1 << 22) + 1;

#[test]
fn a_signal_removes_the_temporary_files_and_stale_ones_are_swept() {
    use std::os::unix::process::ExitStatusExt as _;
    let dir = setup("signals");
    for (signal, name) in [(libc::SIGINT, "INT"), (libc::SIGTERM, "TERM")] {
        // The reference at 512² takes seconds: long enough to be interrupted mid-render.
        let mut child = dvr_command(
            &[
                "render",
                "scene.toml",
                "-o",
                "slow.png",
                "--exr",
                "slow.exr",
                "--method",
                "reference",
                "--width",
                "512",
                "--height",
                "512",
                "--step",
                "0.001",
            ],
            &dir,
        )
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn dvr");
        let started = Instant::now();
        while leftover_temporaries(&dir).len() < 2 {
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "SIG{name}: no temporary files appeared"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        // SAFETY: kill has no memory-safety preconditions; the pid is our live child's.
        unsafe { libc::kill(child.id() as libc::pid_t, signal) };
        let status = child.wait().expect("wait");
        assert_eq!(
            status.signal(),
            Some(signal),
            "SIG{name} ends it as the signal would"
        );
        assert!(
            leftover_temporaries(&dir).is_empty(),
            "SIG{name}: {:?}",
            leftover_temporaries(&dir)
        );
        assert!(!dir.join("slow.png").exists() && !dir.join("slow.exr").exists());
    }
    // A sweep and a bench interrupted: their temporary files go, the sweep's rows stay.
    let slow_sweep = [
        "sweep",
        "scene.toml",
        "--vary",
        "step=0.02,0.019,0.018,0.017,0.016,0.015,0.014,0.013,0.012,0.011,0.01",
        "--out",
        "sweep",
        "--frames",
        "200",
        "--width",
        "128",
        "--height",
        "128",
    ];
    let slow_bench = [
        "bench",
        "scene.toml",
        "--frames",
        "100000",
        "--exr",
        "bench.exr",
    ];
    let sweep_dir = dir.join("sweep");
    for (args, watched, signal) in [
        (&slow_sweep[..], &sweep_dir, libc::SIGTERM),
        (&slow_bench[..], &dir, libc::SIGINT),
    ] {
        let mut child = dvr_command(args, &dir)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn dvr");
        let started = Instant::now();
        while !watched.is_dir() || leftover_temporaries(watched).is_empty() {
            assert!(
                started.elapsed() < Duration::from_secs(60),
                "{args:?}: no temporary file"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        // SAFETY: as above.
        unsafe { libc::kill(child.id() as libc::pid_t, signal) };
        let status = child.wait().expect("wait");
        assert_eq!(status.signal(), Some(signal), "{args:?}");
        assert!(leftover_temporaries(watched).is_empty(), "{args:?}");
    }
    assert!(
        sweep_dir.join("results.partial.csv").is_file(),
        "the rows measured so far"
    );
    assert!(!sweep_dir.join("results.csv").exists() && !dir.join("bench.exr").exists());
    // SIGKILL leaves them; the next run in the directory sweeps those of dead processes and
    // keeps a live one's (this test's own process stands for one).
    let dead = dir.join(format!(".dvr-{DEAD_PID}-killed.part"));
    let live = dir.join(format!(".dvr-{}-running.part", std::process::id()));
    std::fs::write(&dead, b"").expect("dead");
    std::fs::write(&live, b"").expect("live");
    let output = run_dvr(&["render", "scene.toml", "-o", "next.png"], &dir);
    assert_success(&output, "the next run");
    assert!(!dead.exists(), "a dead process's temporary file is swept");
    assert!(live.exists(), "a live process's temporary file is kept");
}

#[test]
fn four_renders_into_one_output_at_once_leave_one_whole_image() {
    let dir = setup("concurrent");
    let children: Vec<_> = (0..4)
        .map(|_| {
            dvr_command(
                &["render", "scene.toml", "-o", "one.png", "--exr", "one.exr"],
                &dir,
            )
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn dvr")
        })
        .collect();
    for child in children {
        let output = child.wait_with_output().expect("wait");
        assert_success(&output, "a concurrent render");
    }
    assert!(
        leftover_temporaries(&dir).is_empty(),
        "{:?}",
        leftover_temporaries(&dir)
    );
    let output = run_dvr(&["render", "scene.toml", "-o", "alone.png"], &dir);
    assert_success(&output, "a render alone");
    let output = run_dvr(&["compare", "one.png", "alone.png", "--max-abs", "0"], &dir);
    assert_success(&output, "the file the four left is one whole image");
    let output = run_dvr(
        &["compare", "one.exr", "one.png", "--max-abs", "0.002"],
        &dir,
    );
    assert_success(&output, "and its EXR is the same render");
}

/// Holds `dir`'s sweep lock as a running sweep with process id `pid` would.
struct HeldLock {
    _file: std::fs::File,
}

impl HeldLock {
    fn take(dir: &Path, pid: u32) -> Self {
        use std::os::unix::io::AsRawFd as _;
        let path = dir.join(".dvr-sweep.lock");
        std::fs::write(&path, pid.to_string()).expect("lock file");
        let file = std::fs::File::open(&path).expect("lock file");
        // SAFETY: `file` is open for the whole call.
        let locked = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        assert_eq!(locked, 0, "flock");
        Self { _file: file }
    }
}

#[test]
fn a_sweep_locks_its_directory_and_replaces_its_results_as_one_set() {
    let dir = setup("sweeps");
    let sweep = |extra: &[&str]| {
        let mut args = vec!["sweep", "scene.toml", "--out", "out", "--frames", "1"];
        args.extend_from_slice(&["--warmup", "0"]);
        args.extend_from_slice(extra);
        args.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    let run = |args: &[String]| {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        run_dvr(&args, &dir)
    };
    let out = dir.join("out");
    let set = [
        "results.csv",
        "results.json",
        "error_vs_time.png",
        "time_vs_samples.png",
    ];
    let read_set = || -> Vec<Vec<u8>> {
        set.iter()
            .map(|name| std::fs::read(out.join(name)).expect("result"))
            .collect()
    };
    let output = run(&sweep(&["--vary", "step=0.02"]));
    assert_success(&output, "the first sweep");
    let earlier = read_set();
    // A second sweep into a directory a running sweep holds is refused, naming its pid.
    {
        let _held = HeldLock::take(&out, 4242);
        let output = run(&sweep(&["--vary", "step=0.04"]));
        assert_refused(&output, "a locked --out", "another dvr sweep (pid 4242)");
        assert_eq!(read_set(), earlier);
    }
    // A sweep that fails while writing (its plots exceed a file-size limit) keeps the earlier
    // set whole: no file of the new one, no temporary file.
    let args = sweep(&["--vary", "step=0.04,0.05"]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let output = run_dvr_with_fault(&args, &dir, WriteFault::FileSizeLimit(8192));
    assert_eq!(output.status.code(), Some(2), "{}", stderr(&output));
    assert!(
        stderr(&output).contains("File too large"),
        "{}",
        stderr(&output)
    );
    assert_eq!(read_set(), earlier, "all of the old set, none of the new");
    assert!(
        leftover_temporaries(&out).is_empty(),
        "{:?}",
        leftover_temporaries(&out)
    );
    let names: Vec<String> = std::fs::read_dir(&out)
        .expect("out")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert!(!names.iter().any(|n| n.ends_with(".tmp")), "{names:?}");
    // The rows measured before the failure are kept beside the old set.
    let partial = std::fs::read_to_string(out.join("results.partial.csv")).expect("partial");
    assert_eq!(partial.lines().count(), 3, "header and two rows: {partial}");
    // Settings the command line gives twice, or silently not at all.
    let refusals: [(&[&str], &str); 5] = [
        (
            &["--vary", "step=0.02,0.04", "--step", "0.03"],
            "--step is also set by --vary step=0.02",
        ),
        (
            &["--vary", "slices=10", "--step", "0.03"],
            "--step is also set by --vary slices=10",
        ),
        (
            &["--vary", "method=rc-beta", "--early-termination", "0.9"],
            "--early-termination is also set by --vary method=rc-beta",
        ),
        (&["--vary", "step=0.02,0.020"], "0.020 is given twice"),
        (
            &["--vary", "framebuffer=rgba8,rgba8"],
            "rgba8 is given twice",
        ),
    ];
    for (extra, says) in refusals {
        let output = run(&sweep(extra));
        assert_refused(&output, &extra.join(" "), says);
    }
    std::fs::write(dir.join("a-file"), b"").expect("file");
    let output = run_dvr(
        &[
            "sweep",
            "scene.toml",
            "--vary",
            "step=0.02",
            "--out",
            "a-file",
        ],
        &dir,
    );
    assert_refused(
        &output,
        "--out a file",
        "--out exists and is not a directory",
    );
    assert_eq!(read_set(), earlier);
}

/// `values` as a raw f64 volume `name` with its sidecar in `dir`, and a scene reading it.
fn write_f64_volume(dir: &Path, name: &str, values: &[f64], n: u64) {
    std::fs::write(
        dir.join(format!("{name}.raw")),
        encode(values, SampleType::F64, false),
    )
    .expect("raw");
    std::fs::write(
        dir.join(format!("{name}.json")),
        sidecar([n, n, n], "f64", "little"),
    )
    .expect("sidecar");
    let scene = scene().replace(SYNTHETIC, &format!("path = \"{name}.raw\""));
    std::fs::write(dir.join(format!("{name}.toml")), scene).expect("scene");
}

#[test]
fn f64_data_far_from_zero_keeps_its_precision() {
    let dir = setup("f64");
    let n = 12u64;
    let ramp: Vec<f64> = (0..n * n * n)
        .map(|i| {
            let [x, y, z] = [i % n, i / n % n, i / (n * n)];
            (x + y + z) as f64 / (3 * (n - 1)) as f64
        })
        .collect();
    let far: Vec<f64> = ramp.iter().map(|v| 1e12 + v).collect();
    write_f64_volume(&dir, "near", &ramp, n);
    write_f64_volume(&dir, "far", &far, n);
    let output = run_dvr(&["info", "far.raw"], &dir);
    assert_success(&output, "info");
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(
        text.contains("range    [1000000000000, 1000000000001]"),
        "{text}"
    );
    for name in ["near", "far"] {
        let output = run_dvr(
            &[
                "render",
                &format!("{name}.toml"),
                "-o",
                &format!("{name}.png"),
                "--exr",
                &format!("{name}.exr"),
            ],
            &dir,
        );
        assert_success(&output, name);
    }
    // f64 holds 1e12 + v to 2^-13 (its half ulp there); the transfer function's slopes are
    // at most 1 and a ray's colour and opacity sum at most twice that per unit of s: 1e-3
    // bounds the image difference with room. Collapsed to one f32 (as before), the far
    // volume rendered blank: 0.4 off.
    let output = run_dvr(
        &["compare", "far.exr", "near.exr", "--max-abs", "1e-3"],
        &dir,
    );
    assert_success(&output, "far against near");
    // The library's own view: the range and the scalars.
    let loaded = dvr::volume::load(&dir.join("far.raw")).expect("far");
    let near = dvr::volume::load(&dir.join("near.raw")).expect("near");
    assert_eq!(loaded.volume.value_range(), [1e12, 1e12 + 1.0]);
    for i in [0usize, 100, 1727] {
        let d = (loaded.volume.scalar_at(i) - near.volume.scalar_at(i)).abs();
        assert!(d < 2.5e-4, "voxel {i}: {d}");
    }
}

#[test]
fn bad_values_are_named_briefly_and_for_what_they_are() {
    let dir = setup("messages");
    let scene_with = |name: &str, text: String| {
        std::fs::write(dir.join(name), text).expect("scene");
    };
    scene_with(
        "unit.toml",
        scene().replace("[camera]", "opacity_unit = 1e-300\n[camera]"),
    );
    scene_with(
        "misplaced.toml",
        scene().replace("size = [16, 16, 16]", "size = [16, 16, 16]\ntransfer = 5")
            .replace("[transfer]\npoints = [[0.0, 0,0,0, 0.0], [0.5, 1.0,0.5,0.2, 0.05], [1.0, 1,1,1, 0.3]]\n", ""),
    );
    scene_with(
        "fov.toml",
        scene().replace("[camera]", "[camera]\nfov_y = 1e-5"),
    );
    // What `/proc/self/environ` holds: NUL-separated text, quoted escaped and short.
    let secret = "TOKEN=a-secret-that-runs-on-and-on-".repeat(20);
    scene_with(
        "environ.toml",
        format!("SHELL=/bin/bash\0HOME=/root\0{secret}\0"),
    );
    let cases: [(&[&str], &str); 4] = [
        (&["render", "unit.toml", "-o", "x.png"], "got 1e-300"),
        (
            &["render", "misplaced.toml", "-o", "x.png"],
            "unknown keys, ignored: `volume.transfer`",
        ),
        (
            &["render", "fov.toml", "-o", "x.png"],
            "must lie in [1e-4, 180) degrees",
        ),
        (
            &["render", "environ.toml", "-o", "x.png"],
            "(in `SHELL=/bin/bash\\u{0}HOME=/root\\u{0}TOKEN=",
        ),
    ];
    for (args, says) in cases {
        let output = run_dvr(args, &dir);
        assert_refused(&output, &args.join(" "), says);
        let text = stderr(&output);
        assert!(text.len() < 300 && !text.contains('\0'), "{text}");
    }
    // A tiny memory budget is said in KiB, not as "0.0 MiB".
    let output = dvr_command(&["render", "scene.toml", "-o", "x.png"], &dir)
        .env("DVR_MEMORY_BUDGET", "1K")
        .output()
        .expect("run dvr");
    assert_refused(&output, "DVR_MEMORY_BUDGET=1K", "1.0 KiB available");
    // A NIfTI scaled by a 39-digit slope: `dvr info` writes it in scientific form.
    let mut nifti = Nifti::new(&[4, 4, 4], SampleType::U8);
    nifti.scl_slope = 1.2345678e38;
    std::fs::write(dir.join("slope.nii"), nifti.file(&[1u8; 64])).expect("nifti");
    let output = run_dvr(&["info", "slope.nii"], &dir);
    let text = String::from_utf8_lossy(&output.stdout).into_owned() + &stderr(&output);
    assert!(text.contains("scaled by 1.2345678"), "{text}");
    assert!(text.contains("e38"), "{text}");
    assert!(
        !text.contains("000000000000"),
        "no number written out in 39 digits: {text}"
    );
    // `--help` into a full disk is an error, not a silent success.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .expect("/dev/full");
    let output = Command::new(env!("CARGO_BIN_EXE_dvr"))
        .arg("--help")
        .stdout(full)
        .output()
        .expect("run dvr");
    assert_refused(
        &output,
        "--help > /dev/full",
        "cannot write to standard output",
    );
}

#[test]
fn settings_that_lose_data_in_silence_are_warned_about() {
    let dir = setup("warnings");
    // Colours above a half float's 65504 saturate an rgba16f framebuffer.
    std::fs::write(
        dir.join("bright.toml"),
        scene()
            .replace("[1.0, 1,1,1, 0.3]", "[1.0, 1e5,1,1, 0.3]")
            .replace("rgba32f", "rgba16f"),
    )
    .expect("scene");
    let output = run_dvr(&["render", "bright.toml", "-o", "bright.png"], &dir);
    assert_success(&output, "a bright scene");
    assert!(
        stderr(&output).contains("warning: render.framebuffer = \"rgba16f\" holds at most 65504"),
        "{}",
        stderr(&output)
    );
    // A calibration cache that cannot be written is said, and the render goes on.
    std::fs::write(dir.join("calibrated.toml"), scene().replace(STEP, "")).expect("scene");
    let output = dvr_command(
        &[
            "render",
            "calibrated.toml",
            "-o",
            "x.png",
            "--tolerance",
            "0.01",
        ],
        &dir,
    )
    .env("DVR_CACHE_DIR", "/dev/null/cache")
    .output()
    .expect("run dvr");
    assert_success(&output, "an unusable cache");
    assert!(
        stderr(&output).contains("the calibration cache /dev/null/cache cannot be written"),
        "{}",
        stderr(&output)
    );
}

//! Volume files read back: a round trip for each format (NIfTI-1 plain and gzip in either byte
//! order, NRRD attached and detached, raw and gzip, raw + JSON) and every voxel type, written
//! by the helpers in `volume_files` and compared voxel by voxel; and the header features each
//! format has (4-D files, scaling, offsets, spacing, space directions, skips), the non-finite
//! policy, and `dvr info`.

mod volume_files;

use std::path::Path;
#[cfg(feature = "cli")]
use std::process::Command;

use dvr::volume::raw::SampleType;
use dvr::volume::{load, Loaded, VoxelData};
use volume_files::*;

const DIMS: [u32; 3] = [5, 4, 3];
const N: usize = 60;

/// Values that cover `t`'s range, its ends included.
fn values(t: SampleType) -> Vec<f64> {
    (0..N)
        .map(|i| {
            let i = i as f64;
            let (lo, hi) = match t {
                SampleType::U8 => (0.0, 255.0),
                SampleType::I8 => (-128.0, 127.0),
                SampleType::U16 => (0.0, 65535.0),
                SampleType::I16 => (-32768.0, 32767.0),
                SampleType::U32 => (0.0, 4_294_967_295.0),
                SampleType::I32 => (-2_147_483_648.0, 2_147_483_647.0),
                SampleType::F32 => return i * 0.37 - 7.5,
                SampleType::F64 => return i * 0.1 - 3.3,
            };
            match i as usize {
                0 => lo,
                1 => hi,
                k => lo + ((k as f64 * 7919.0 * 104_729.0) % (hi - lo + 1.0)).floor(),
            }
        })
        .collect()
}

/// The GPU type a sample type arrives as, with these values (docs/FORMATS.md).
fn gpu_type(t: SampleType) -> &'static str {
    match t {
        SampleType::U8 => "u8",
        SampleType::U16 => "u16",
        SampleType::I8 | SampleType::I16 => "i16",
        _ => "f32",
    }
}

fn expected(t: SampleType, v: f64) -> f64 {
    match t {
        SampleType::U32 | SampleType::I32 | SampleType::F32 | SampleType::F64 => {
            f64::from(v as f32)
        }
        _ => v,
    }
}

fn check(loaded: &Loaded, t: SampleType, spacing: [f64; 3], what: &str) {
    let volume = &loaded.volume;
    assert_eq!(volume.dims(), DIMS, "{what}");
    assert_eq!(volume.spacing(), spacing, "{what}");
    assert_eq!(loaded.file_type, t, "{what}");
    assert_eq!(volume.data().type_name(), gpu_type(t), "{what}: {t}");
    let want = values(t);
    for (i, &v) in want.iter().enumerate() {
        assert_eq!(
            volume.data().value(i),
            expected(t, v),
            "{what}: {t} voxel {i}"
        );
    }
    let lo = want
        .iter()
        .map(|&v| expected(t, v))
        .fold(f64::INFINITY, f64::min);
    let hi = want
        .iter()
        .map(|&v| expected(t, v))
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(
        volume.window(),
        [lo, hi],
        "{what}: default window = data range"
    );
    let expected_warnings = usize::from(matches!(t, SampleType::U32 | SampleType::I32));
    assert_eq!(
        loaded.warnings.len(),
        expected_warnings,
        "{what}: {t}: {:?}",
        loaded.warnings
    );
}

fn write(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).expect("write test file");
}

#[test]
fn raw_round_trip_every_type_and_byte_order() {
    let dir = scratch("formats", "raw");
    for t in SampleType::ALL {
        for (big, endian) in [(false, "little"), (true, "big")] {
            let path = dir.join(format!("{t}-{endian}.raw"));
            write(&path, &encode(&values(t), t, big));
            write(
                &path.with_extension("json"),
                &sidecar([5, 4, 3], t.name(), endian),
            );
            let loaded = load(&path).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(loaded.format, "raw");
            check(&loaded, t, [1.0, 2.0, 3.0], &format!("raw {endian}"));
        }
    }
}

#[test]
fn raw_save_and_open_round_trip() {
    let dir = scratch("formats", "raw-save");
    for data in [
        VoxelData::U8((0..N as u8).collect()),
        VoxelData::U16((0..N as u16).map(|v| v * 1000).collect()),
        VoxelData::I16((0..N as i16).map(|v| v * 500 - 15000).collect()),
        VoxelData::F32((0..N).map(|v| v as f32 * 0.5).collect()),
    ] {
        let volume = dvr::volume::Volume::new(DIMS, [0.5, 1.0, 2.0], data).expect("volume");
        let path = dir.join(format!("{}.raw", volume.data().type_name()));
        dvr::volume::raw::save(&volume, &path).expect("save");
        assert_eq!(dvr::volume::open(&path).expect("open"), volume);
    }
}

#[test]
fn nifti_round_trip_every_type_plain_and_gzip_either_byte_order() {
    let dir = scratch("formats", "nifti");
    for t in SampleType::ALL {
        for big in [false, true] {
            let mut header = Nifti::new(&[5, 4, 3], t);
            header.big_endian = big;
            header.pixdim = [1.0, 0.5, 2.0, 3.0, 1.0, 1.0, 1.0, 1.0];
            let file = header.file(&encode(&values(t), t, big));
            for (name, bytes) in [
                (format!("{t}-{big}.nii"), file.clone()),
                (format!("{t}-{big}.nii.gz"), gzip(&file)),
            ] {
                let path = dir.join(&name);
                write(&path, &bytes);
                let loaded = load(&path).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(loaded.format, "NIfTI-1");
                check(&loaded, t, [0.5, 2.0, 3.0], &name);
                // The in-memory parser agrees.
                let again = dvr::volume::nifti::from_bytes(&bytes, &path).expect("from_bytes");
                assert_eq!(again.volume, loaded.volume);
            }
        }
    }
}

#[test]
fn nrrd_round_trip_every_type_attached_and_detached_raw_and_gzip() {
    let dir = scratch("formats", "nrrd");
    for t in SampleType::ALL {
        for big in [false, true] {
            let data = encode(&values(t), t, big);
            for encoding in ["raw", "gzip"] {
                let payload = if encoding == "gzip" {
                    gzip(&data)
                } else {
                    data.clone()
                };
                let mut fields = nrrd_fields(DIMS, t, encoding, big);
                fields.push(("spacings", "0.5 2 3".into()));
                // Attached.
                let mut file = nrrd_header(&fields);
                file.extend_from_slice(&payload);
                let path = dir.join(format!("{t}-{big}-{encoding}.nrrd"));
                write(&path, &file);
                let loaded = load(&path).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(loaded.format, "NRRD");
                check(&loaded, t, [0.5, 2.0, 3.0], &format!("{}", path.display()));
                let again = dvr::volume::nrrd::from_bytes(&file, &path).expect("from_bytes");
                assert_eq!(again.volume, loaded.volume);
                // Detached.
                let data_name = format!("{t}-{big}-{encoding}.data");
                write(&dir.join(&data_name), &payload);
                fields.push(("data file", data_name));
                let header = dir.join(format!("{t}-{big}-{encoding}.nhdr"));
                write(&header, &nrrd_header(&fields));
                let loaded = load(&header).unwrap_or_else(|e| panic!("{e}"));
                check(
                    &loaded,
                    t,
                    [0.5, 2.0, 3.0],
                    &format!("{}", header.display()),
                );
            }
        }
    }
}

#[test]
fn sixteen_bit_data_stays_sixteen_bit() {
    let dir = scratch("formats", "sixteen");
    let path = dir.join("ct.nii.gz");
    let t = SampleType::U16;
    write(
        &path,
        &gzip(&Nifti::new(&[5, 4, 3], t).file(&encode(&values(t), t, false))),
    );
    let loaded = load(&path).expect("load");
    assert!(matches!(loaded.volume.data(), VoxelData::U16(_)));
    assert_eq!(loaded.volume.data().bytes_per_voxel(), 2);
}

#[test]
fn nifti_four_d_uses_the_first_volume_and_says_so() {
    let dir = scratch("formats", "nifti-4d");
    let t = SampleType::I16;
    let first = values(t);
    let mut all = first.clone();
    all.extend(first.iter().map(|v| v / 2.0));
    all.extend(first.iter().map(|v| v / 3.0));
    for gz in [false, true] {
        let file = Nifti::new(&[5, 4, 3, 3], t).file(&encode(&all, t, false));
        let path = dir.join(if gz { "t.nii.gz" } else { "t.nii" });
        write(&path, &if gz { gzip(&file) } else { file });
        let loaded = load(&path).expect("load");
        assert_eq!(loaded.volume.dims(), DIMS);
        for (i, v) in first.iter().enumerate() {
            assert_eq!(loaded.volume.data().value(i), *v);
        }
        assert_eq!(loaded.warnings.len(), 1, "{:?}", loaded.warnings);
        assert!(loaded.warnings[0].contains("3 volumes; using the first"));
        assert!(loaded.warnings[0].contains("t.nii"), "names the file");
    }
}

#[test]
fn nifti_scaling_vox_offset_and_spacing() {
    let dir = scratch("formats", "nifti-scaling");
    let t = SampleType::U16;
    let raw: Vec<f64> = (0..N).map(|i| (i * 100) as f64).collect();
    let data = encode(&raw, t, false);

    // Integral scaling keeps integers: the CT case (u16 stored, inter -1024) becomes i16.
    let mut h = Nifti::new(&[5, 4, 3], t);
    h.scl_slope = 1.0;
    h.scl_inter = -1024.0;
    h.vox_offset = 400.0; // an extension's worth of bytes before the data
    h.pixdim = [-1.0, -0.8, 0.9, 0.0, 0.0, 0.0, 0.0, 0.0]; // negative: its size; 0: absent
    let path = dir.join("ct.nii");
    write(&path, &h.file(&data));
    let loaded = load(&path).expect("load");
    assert!(matches!(loaded.volume.data(), VoxelData::I16(_)));
    assert_eq!(loaded.scaling, Some((1.0, -1024.0)));
    assert_eq!(loaded.volume.spacing(), [0.8, 0.9, 1.0]);
    assert_eq!(
        loaded.warnings.len(),
        1,
        "pixdim[3] = 0: {:?}",
        loaded.warnings
    );
    for (i, v) in raw.iter().enumerate() {
        assert_eq!(loaded.volume.data().value(i), v - 1024.0);
    }
    assert_eq!(loaded.volume.window(), [-1024.0, 5900.0 - 1024.0]);

    // Fractional scaling gives f32.
    h.scl_slope = 0.5;
    h.scl_inter = 0.25;
    write(&path, &h.file(&data));
    let loaded = load(&path).expect("load");
    assert!(matches!(loaded.volume.data(), VoxelData::F32(_)));
    for (i, v) in raw.iter().enumerate() {
        assert_eq!(loaded.volume.data().value(i), v * 0.5 + 0.25);
    }

    // A slope of 0 means unset: the stored values, at their type.
    h.scl_slope = 0.0;
    h.scl_inter = 7.0;
    write(&path, &h.file(&data));
    let loaded = load(&path).expect("load");
    assert_eq!(loaded.scaling, None);
    assert!(matches!(loaded.volume.data(), VoxelData::U16(_)));
    assert_eq!(loaded.volume.data().value(5), 500.0);

    // vox_offset 0 in a single file: the data follows the header's 352 bytes.
    h.vox_offset = 0.0;
    let mut file = h.header();
    file.extend([0u8; 4]);
    file.extend(&data);
    write(&path, &file);
    assert_eq!(load(&path).expect("load").volume.data().value(7), 700.0);
}

#[test]
fn wide_integers_that_fit_sixteen_bits_are_stored_as_such() {
    let dir = scratch("formats", "narrow");
    for (t, vals, want) in [
        (SampleType::I32, vec![-3.0, 30000.0], "i16"),
        (SampleType::U32, vec![0.0, 65535.0], "u16"),
        (SampleType::I32, vec![0.0, 40000.0], "u16"),
        (SampleType::I32, vec![-1.0, 40000.0], "f32"),
    ] {
        let mut all = vals.clone();
        all.resize(N, vals[0]);
        let path = dir.join(format!("{t}-{want}.nii"));
        write(
            &path,
            &Nifti::new(&[5, 4, 3], t).file(&encode(&all, t, false)),
        );
        let loaded = load(&path).expect("load");
        assert_eq!(loaded.volume.data().type_name(), want, "{vals:?}");
        assert_eq!(loaded.volume.value_range(), [vals[0], vals[1]]);
        assert!(loaded.warnings.is_empty(), "exact: {:?}", loaded.warnings);
    }
}

#[test]
fn non_finite_floats_map_to_the_window_low_end_with_a_counted_warning() {
    let dir = scratch("formats", "non-finite");
    let mut vals: Vec<f64> = (0..N).map(|i| i as f64 - 10.0).collect();
    vals[3] = f64::NAN;
    vals[4] = f64::INFINITY;
    vals[5] = f64::NEG_INFINITY;
    for t in [SampleType::F32, SampleType::F64] {
        let path = dir.join(format!("{t}.nii"));
        write(
            &path,
            &Nifti::new(&[5, 4, 3], t).file(&encode(&vals, t, false)),
        );
        let loaded = load(&path).expect("load");
        let v = &loaded.volume;
        assert_eq!(v.window(), [-10.0, 49.0], "the window ignores them");
        for i in 3..6 {
            assert_eq!(v.data().value(i), -10.0, "replaced by the low end");
            assert_eq!(v.scalar(i as u32, 0, 0), 0.0);
        }
        assert_eq!(loaded.warnings.len(), 1);
        assert!(
            loaded.warnings[0].contains("3 of 60 voxels are NaN or infinite"),
            "{}",
            loaded.warnings[0]
        );
        let (_, warnings) = dvr::volume::open_with_warnings(&path).expect("open");
        assert_eq!(warnings, loaded.warnings);
    }
}

#[test]
fn nrrd_space_directions_skips_and_four_d() {
    let dir = scratch("formats", "nrrd-features");
    let t = SampleType::I16;
    let data = encode(&values(t), t, true);

    // Axis-aligned directions in any order and sign: their lengths are the spacing.
    let mut fields = nrrd_fields(DIMS, t, "raw", true);
    fields.push(("space", "left-posterior-superior".into()));
    fields.push(("space directions", "(0,-0.5,0) (2,0,0) (0,0,3)".into()));
    fields.push(("space origin", "(1,2,3)".into()));
    fields.push(("kinds", "domain domain domain".into()));
    // Two junk lines, then 5 junk bytes, before the data.
    fields.push(("line skip", "2".into()));
    fields.push(("byte skip", "5".into()));
    let mut file = nrrd_header(&fields);
    file.extend(b"junk line one\nline two\n01234");
    file.extend(&data);
    let path = dir.join("dirs.nrrd");
    write(&path, &file);
    let loaded = load(&path).unwrap_or_else(|e| panic!("{e}"));
    check(&loaded, t, [0.5, 2.0, 3.0], "space directions");

    // byte skip -1: the data ends the file, whatever comes before it.
    let mut fields = nrrd_fields(DIMS, t, "raw", true);
    fields.push(("data file", "tail.raw".into()));
    fields.push(("byte skip", "-1".into()));
    write(&dir.join("tail.nhdr"), &nrrd_header(&fields));
    let mut tail = b"some preamble of unknown length".to_vec();
    tail.extend(&data);
    write(&dir.join("tail.raw"), &tail);
    check(
        &load(&dir.join("tail.nhdr")).expect("load"),
        t,
        [1.0; 3],
        "byte skip -1",
    );

    // 4-D: the first volume, with a warning.
    let mut all = data.clone();
    all.extend(&data);
    let mut fields = nrrd_fields(DIMS, t, "gzip", true);
    fields[1].1 = "4".into();
    fields[2].1 = "5 4 3 2".into();
    let mut file = nrrd_header(&fields);
    file.extend(gzip(&all));
    let path = dir.join("four.nrrd");
    write(&path, &file);
    let loaded = load(&path).expect("load");
    assert_eq!(loaded.volume.dims(), DIMS);
    assert_eq!(loaded.warnings.len(), 1);
    assert!(loaded.warnings[0].contains("2 volumes; using the first"));
}

// `dvr info` is the command line's (the `cli` feature).
#[cfg(feature = "cli")]
#[test]
fn info_describes_a_volume() {
    let dir = scratch("formats", "info");
    let t = SampleType::I16;
    let mut h = Nifti::new(&[5, 4, 3, 2], t);
    h.pixdim = [1.0, 0.5, 2.0, 3.0, 1.0, 1.0, 1.0, 1.0];
    let mut both = values(t);
    both.extend(values(t));
    let path = dir.join("head.nii.gz");
    write(&path, &gzip(&h.file(&encode(&both, t, false))));
    let out = Command::new(env!("CARGO_BIN_EXE_dvr"))
        .args(["info", path.to_str().expect("utf-8 path")])
        .output()
        .expect("run dvr");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    for want in [
        "format   NIfTI-1",
        "dims     5 x 4 x 3",
        "spacing  [0.5, 2.0, 3.0]",
        "type     i16 (file: i16)",
        "range    [-32768, 32767]",
        "gpu      0.0 MiB (R16_UNORM)",
        "histogram (window [-32768, 32767], 16 bins)",
    ] {
        assert!(stdout.contains(want), "{want:?} in\n{stdout}");
    }
    let bins: u64 = stdout
        .lines()
        .skip_while(|l| !l.starts_with("histogram"))
        .skip(1)
        .map(|l| {
            l.split_whitespace()
                .nth(1)
                .expect("count")
                .parse::<u64>()
                .expect("count")
        })
        .sum();
    assert_eq!(bins, N as u64, "the histogram counts every voxel");
    assert_eq!(stderr.lines().count(), 1, "one warning: {stderr}");
    assert!(stderr.starts_with("dvr: warning: ") && stderr.contains("head.nii.gz"));
}

/// The fuzz targets' seeds (fuzz/seeds/) are valid files of their formats, so that fuzzing
/// starts from inputs that reach the data paths.
#[test]
fn fuzz_seeds_are_valid_inputs() {
    let seeds = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/seeds");
    let mut count = 0;
    for target in ["nifti", "nrrd", "raw"] {
        let mut entries: Vec<_> = std::fs::read_dir(seeds.join(target))
            .expect("seed dir")
            .map(|e| e.expect("entry").path())
            .collect();
        entries.sort();
        for path in entries {
            let bytes = std::fs::read(&path).expect("seed");
            let result = match target {
                "nifti" => dvr::volume::nifti::from_bytes(&bytes, &path),
                "nrrd" => dvr::volume::nrrd::from_bytes(&bytes, &path),
                _ => {
                    let split = bytes.iter().position(|&b| b == 0).expect("NUL");
                    dvr::volume::raw::from_parts(&bytes[..split], &bytes[split + 1..], &path)
                }
            };
            result.unwrap_or_else(|e| panic!("{e}"));
            count += 1;
        }
    }
    assert!(count >= 12, "{count} seeds");
}

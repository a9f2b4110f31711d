//! Bad volume files, table-driven: each is refused by the library with an `Error::File` that
//! names the right file and says what is wrong, and by `dvr info` with one line on stderr that
//! names the file and an exit code that is neither 0 nor a panic's 101. None may panic, hang or
//! allocate more than the file can justify (the 30000^3 claims below would need 27 TB).
//! The crashers the fuzz targets found are kept at the end of the table.

mod volume_files;

use std::path::Path;
use std::process::Command;

use dvr::volume::raw::SampleType;
use volume_files::*;

struct Case {
    name: &'static str,
    /// Files to write, by name.
    files: Vec<(&'static str, Vec<u8>)>,
    /// The file to open.
    open: &'static str,
    /// The file the error must name.
    names: &'static str,
    /// What the message must say.
    says: &'static str,
}

fn case(
    name: &'static str,
    files: Vec<(&'static str, Vec<u8>)>,
    open: &'static str,
    names: &'static str,
    says: &'static str,
) -> Case {
    Case {
        name,
        files,
        open,
        names,
        says,
    }
}

fn u8_data(n: usize) -> Vec<u8> {
    (0..n).map(|i| i as u8).collect()
}

fn nifti_with(f: impl FnOnce(&mut Nifti)) -> Vec<u8> {
    let mut h = Nifti::new(&[4, 4, 4], SampleType::U8);
    f(&mut h);
    h.file(&u8_data(64))
}

fn nrrd_with(f: impl FnOnce(&mut Vec<(&'static str, String)>), data: &[u8]) -> Vec<u8> {
    let mut fields = nrrd_fields([4, 4, 4], SampleType::U8, "raw", false);
    f(&mut fields);
    let mut out = nrrd_header(&fields);
    out.extend_from_slice(data);
    out
}

fn set(fields: &mut [(&'static str, String)], name: &str, value: &str) {
    for f in fields.iter_mut().filter(|f| f.0 == name) {
        f.1 = value.to_string();
    }
}

/// A gzip stream with its deflate data damaged in the middle.
fn corrupt_gzip(bytes: &[u8]) -> Vec<u8> {
    let mut gz = gzip(bytes);
    let mid = gz.len() / 2;
    for b in &mut gz[mid..mid + 8] {
        *b ^= 0x5a;
    }
    gz
}

/// Data that compresses badly, so that a cut stream is truly short.
fn noise(n: usize) -> Vec<u8> {
    let mut x = 0x1234_5678u32;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            x as u8
        })
        .collect()
}

fn cases() -> Vec<Case> {
    let good_nii = nifti_with(|_| {});
    let big_nii = {
        let mut h = Nifti::new(&[30000, 30000, 30000], SampleType::U8);
        h.vox_offset = 352.0;
        let mut f = h.file(&[]);
        f.resize(4096, 0);
        f
    };
    let noisy_nii = {
        let h = Nifti::new(&[32, 32, 32], SampleType::U8);
        h.file(&noise(32 * 32 * 32))
    };
    let nrrd_gzip = |data: &[u8]| nrrd_with(|f| set(f, "encoding", "gzip"), &gzip(data));
    vec![
        // ---- NIfTI-1
        case(
            "nifti-30000-cubed-on-4k",
            vec![("big.nii", big_nii.clone())],
            "big.nii",
            "big.nii",
            "data is shorter than the header says: the file holds 4096 bytes",
        ),
        case(
            "nifti-gz-30000-cubed-on-small-gzip",
            vec![("big.nii.gz", gzip(&big_nii))],
            "big.nii.gz",
            "big.nii.gz",
            "gzip file can hold",
        ),
        case(
            "nifti-dim-zero",
            vec![("zero.nii", nifti_with(|h| h.dim[2] = 0))],
            "zero.nii",
            "zero.nii",
            "dim[2] is 0; sizes must be positive",
        ),
        case(
            "nifti-dim-negative",
            vec![("neg.nii", nifti_with(|h| h.dim[1] = -4))],
            "neg.nii",
            "neg.nii",
            "dim[1] is -4",
        ),
        case(
            "nifti-rank-out-of-range",
            vec![("rank.nii", nifti_with(|h| h.dim[0] = 9))],
            "rank.nii",
            "rank.nii",
            "dim[0] is 9",
        ),
        case(
            "nifti-dims-overflow",
            vec![(
                "overflow.nii",
                nifti_with(|h| h.dim = [7, 32767, 32767, 32767, 32767, 32767, 32767, 32767]),
            )],
            "overflow.nii",
            "overflow.nii",
            "overflow",
        ),
        case(
            "nifti-truncated-header",
            vec![("short.nii", good_nii[..100].to_vec())],
            "short.nii",
            "short.nii",
            "truncated: 100 bytes, a NIfTI-1 header needs 348",
        ),
        case(
            "nifti-empty-file",
            vec![("empty.nii", Vec::new())],
            "empty.nii",
            "empty.nii",
            "truncated: 0 bytes",
        ),
        case(
            "nifti-data-shorter-than-header-says",
            vec![("cut.nii", good_nii[..352 + 40].to_vec())],
            "cut.nii",
            "cut.nii",
            "data is shorter than the header says: the file holds 392 bytes",
        ),
        case(
            "nifti-gz-corrupt-stream",
            vec![("bad.nii.gz", corrupt_gzip(&noisy_nii))],
            "bad.nii.gz",
            "bad.nii.gz",
            "corrupt or truncated gzip stream",
        ),
        case(
            "nifti-gz-truncated-stream",
            vec![("cut.nii.gz", {
                let gz = gzip(&noisy_nii);
                gz[..gz.len() / 2].to_vec()
            })],
            "cut.nii.gz",
            "cut.nii.gz",
            "corrupt or truncated gzip stream",
        ),
        case(
            "nifti-gz-data-shorter-than-header-says",
            vec![("short.nii.gz", gzip(&good_nii[..352 + 40]))],
            "short.nii.gz",
            "short.nii.gz",
            "data is shorter than the header says: 392 bytes after decompression, 416 expected",
        ),
        case(
            "nifti-gz-truncated-header",
            vec![("head.nii.gz", gzip(&good_nii[..200]))],
            "head.nii.gz",
            "head.nii.gz",
            "truncated: 200 bytes after decompression",
        ),
        case(
            "nifti-unknown-datatype-int64",
            vec![("int64.nii", nifti_with(|h| h.datatype = 1024))],
            "int64.nii",
            "int64.nii",
            "datatype 1024 (int64) is not supported",
        ),
        case(
            "nifti-unknown-datatype-code",
            vec![("odd.nii", nifti_with(|h| h.datatype = 3))],
            "odd.nii",
            "odd.nii",
            "datatype 3 (not a NIfTI datatype) is not supported",
        ),
        case(
            "nifti-complex-datatype",
            vec![("complex.nii", nifti_with(|h| h.datatype = 32))],
            "complex.nii",
            "complex.nii",
            "complex64",
        ),
        case(
            "nifti-bad-magic",
            vec![("magic.nii", nifti_with(|h| h.magic = *b"abc\0"))],
            "magic.nii",
            "magic.nii",
            "not a NIfTI-1 file: magic is",
        ),
        case(
            "nifti-two-file-pair-header",
            vec![("pair.nii", nifti_with(|h| h.magic = *b"ni1\0"))],
            "pair.nii",
            "pair.nii",
            "two-file NIfTI pair",
        ),
        case(
            "nifti-2",
            vec![("two.nii", nifti_with(|h| h.sizeof_hdr = 540))],
            "two.nii",
            "two.nii",
            "NIfTI-2",
        ),
        case(
            "nifti-bad-sizeof-hdr",
            vec![(
                "notnifti.nii",
                b"this is a text file, not a NIfTI one\n".repeat(20),
            )],
            "notnifti.nii",
            "notnifti.nii",
            "sizeof_hdr",
        ),
        case(
            "nifti-vox-offset-inside-header",
            vec![("offset.nii", {
                let mut b = nifti_with(|_| {});
                b[108..112].copy_from_slice(&100.0f32.to_le_bytes());
                b
            })],
            "offset.nii",
            "offset.nii",
            "vox_offset 100 lies inside the 348-byte header",
        ),
        case(
            "nifti-vox-offset-not-whole",
            vec![("frac.nii", {
                let mut b = nifti_with(|_| {});
                b[108..112].copy_from_slice(&(-352.5f32).to_le_bytes());
                b
            })],
            "frac.nii",
            "frac.nii",
            "is not a non-negative whole number of bytes",
        ),
        case(
            "nifti-vox-offset-past-any-file",
            vec![("far.nii", {
                let mut b = nifti_with(|_| {});
                b[108..112].copy_from_slice(&1e30f32.to_le_bytes());
                b
            })],
            "far.nii",
            "far.nii",
            "vox_offset 1.0000000150474662e30 lies past the end of any file",
        ),
        case(
            "nifti-missing-file",
            vec![],
            "absent.nii",
            "absent.nii",
            "cannot read: No such file",
        ),
        case(
            "nifti-directory",
            vec![("dir.nii/inner", Vec::new())],
            "dir.nii",
            "dir.nii",
            "not a regular file",
        ),
        // ---- NRRD
        case(
            "nrrd-not-nrrd",
            vec![("x.nrrd", b"PNG\x89 binary".to_vec())],
            "x.nrrd",
            "x.nrrd",
            "not a NRRD file",
        ),
        case(
            "nrrd-bad-version",
            vec![("v.nrrd", b"NRRD00X1\ntype: uchar\n\n".to_vec())],
            "v.nrrd",
            "v.nrrd",
            "not a NRRD file: the first line is \"NRRD00X1\"",
        ),
        case(
            "nrrd-unknown-version",
            vec![("v9.nrrd", b"NRRD0009\ntype: uchar\n\n".to_vec())],
            "v9.nrrd",
            "v9.nrrd",
            "expected \"NRRD0001\" to \"NRRD0005\"",
        ),
        case(
            "nrrd-sizes-count",
            vec![(
                "s.nrrd",
                nrrd_with(|f| set(f, "sizes", "4 4"), &u8_data(64)),
            )],
            "s.nrrd",
            "s.nrrd",
            "sizes has 2 entries, dimension is 3",
        ),
        case(
            "nrrd-size-zero",
            vec![(
                "z.nrrd",
                nrrd_with(|f| set(f, "sizes", "4 0 4"), &u8_data(64)),
            )],
            "z.nrrd",
            "z.nrrd",
            "size 0 must be positive",
        ),
        case(
            "nrrd-size-negative",
            vec![(
                "n.nrrd",
                nrrd_with(|f| set(f, "sizes", "4 -4 4"), &u8_data(64)),
            )],
            "n.nrrd",
            "n.nrrd",
            "size -4 must be positive",
        ),
        case(
            "nrrd-sizes-overflow",
            vec![(
                "o.nrrd",
                nrrd_with(
                    |f| set(f, "sizes", "4294967295 4294967295 4294967295"),
                    &u8_data(64),
                ),
            )],
            "o.nrrd",
            "o.nrrd",
            "overflow",
        ),
        case(
            "nrrd-30000-cubed-on-small-file",
            vec![(
                "big.nrrd",
                nrrd_with(|f| set(f, "sizes", "30000 30000 30000"), &[0u8; 4000]),
            )],
            "big.nrrd",
            "big.nrrd",
            "data is shorter than the header says: 4000 bytes of data",
        ),
        case(
            "nrrd-gzip-30000-cubed",
            vec![("big.nrrd", {
                let mut fields = nrrd_fields([30000, 30000, 30000], SampleType::U8, "gzip", false);
                fields.push(("spacings", "1 1 1".into()));
                let mut f = nrrd_header(&fields);
                f.extend(gzip(&[0u8; 4000]));
                f
            })],
            "big.nrrd",
            "big.nrrd",
            "bytes of gzip data can hold",
        ),
        case(
            "nrrd-gzip-corrupt",
            vec![("c.nrrd", {
                let mut fields = nrrd_fields([32, 32, 32], SampleType::U8, "gzip", false);
                fields.push(("spacings", "1 1 1".into()));
                let mut f = nrrd_header(&fields);
                f.extend(corrupt_gzip(&noise(32 * 32 * 32)));
                f
            })],
            "c.nrrd",
            "c.nrrd",
            "corrupt or truncated gzip stream",
        ),
        case(
            "nrrd-gzip-data-short",
            vec![("g.nrrd", nrrd_gzip(&u8_data(50)))],
            "g.nrrd",
            "g.nrrd",
            "data is shorter than the header says: 50 bytes after decompression, 64 expected",
        ),
        case(
            "nrrd-raw-data-short",
            vec![("r.nrrd", nrrd_with(|_| {}, &u8_data(63)))],
            "r.nrrd",
            "r.nrrd",
            "data is shorter than the header says: 63 bytes of data",
        ),
        case(
            "nrrd-encoding-unsupported",
            vec![(
                "e.nrrd",
                nrrd_with(|f| set(f, "encoding", "bzip2"), &u8_data(64)),
            )],
            "e.nrrd",
            "e.nrrd",
            "encoding \"bzip2\" is not supported",
        ),
        case(
            "nrrd-type-unsupported",
            vec![(
                "t.nrrd",
                nrrd_with(|f| set(f, "type", "int64"), &u8_data(64)),
            )],
            "t.nrrd",
            "t.nrrd",
            "type \"int64\" is not supported",
        ),
        case(
            "nrrd-type-unknown",
            vec![(
                "t.nrrd",
                nrrd_with(|f| set(f, "type", "quaternion"), &u8_data(64)),
            )],
            "t.nrrd",
            "t.nrrd",
            "type \"quaternion\" is not a NRRD type",
        ),
        case(
            "nrrd-oblique-space-directions",
            vec![(
                "ob.nrrd",
                nrrd_with(
                    |f| f.push(("space directions", "(0.7,0.7,0) (0,1,0) (0,0,1)".into())),
                    &u8_data(64),
                ),
            )],
            "ob.nrrd",
            "ob.nrrd",
            "not axis-aligned",
        ),
        case(
            "nrrd-vector-axis",
            vec![(
                "vec.nrrd",
                nrrd_with(
                    |f| f.push(("kinds", "RGB-color domain domain".into())),
                    &u8_data(64),
                ),
            )],
            "vec.nrrd",
            "vec.nrrd",
            "axis 0 is of kind \"RGB-color\", not spatial",
        ),
        case(
            "nrrd-missing-type",
            vec![(
                "m.nrrd",
                nrrd_with(|f| f.retain(|x| x.0 != "type"), &u8_data(64)),
            )],
            "m.nrrd",
            "m.nrrd",
            "the header has no \"type\" field",
        ),
        case(
            "nrrd-malformed-line",
            vec![("l.nrrd", b"NRRD0004\ntype uchar\n\n".to_vec())],
            "l.nrrd",
            "l.nrrd",
            "header line 2 is \"type uchar\"",
        ),
        case(
            "nrrd-duplicate-field",
            vec![(
                "d.nrrd",
                nrrd_with(|f| f.push(("sizes", "4 4 4".into())), &u8_data(64)),
            )],
            "d.nrrd",
            "d.nrrd",
            "field \"sizes\" is given twice",
        ),
        case(
            "nrrd-header-without-end",
            vec![("h.nrrd", {
                let mut f = b"NRRD0004\n".to_vec();
                f.extend(vec![b'#'; 1_100_000]);
                f
            })],
            "h.nrrd",
            "h.nrrd",
            "the header is longer than 1048576 bytes",
        ),
        case(
            "nrrd-megabyte-of-fields",
            vec![("many.nrrd", {
                // 90000 unknown fields (most of a megabyte): parsed in linear time, one
                // warning for them all, then the missing data is the error.
                let mut f = nrrd_with(|_| {}, &[]);
                f.pop();
                for i in 0..90_000 {
                    f.extend(format!("x{i}: y\n").bytes());
                }
                f.extend(b"\n");
                f
            })],
            "many.nrrd",
            "many.nrrd",
            "data is shorter than the header says: 0 bytes of data",
        ),
        case(
            "nrrd-nhdr-without-data-file",
            vec![("x.nhdr", {
                let mut f = nrrd_with(|_| {}, &[]);
                f.pop(); // no blank line: a detached header that forgot its data file
                f
            })],
            "x.nhdr",
            "x.nhdr",
            "neither a data file field nor a blank line",
        ),
        case(
            "nrrd-detached-data-missing",
            vec![(
                "x.nhdr",
                nrrd_with(|f| f.push(("data file", "x.raw".into())), &[]),
            )],
            "x.nhdr",
            "x.raw",
            "cannot read: No such file",
        ),
        case(
            "nrrd-detached-data-short",
            vec![
                (
                    "y.nhdr",
                    nrrd_with(|f| f.push(("data file", "y.raw".into())), &[]),
                ),
                ("y.raw", u8_data(10)),
            ],
            "y.nhdr",
            "y.raw",
            "data is shorter than the header says: 10 bytes of data",
        ),
        case(
            "nrrd-multi-file-data",
            vec![(
                "l.nhdr",
                nrrd_with(|f| f.push(("data file", "slice%03d.raw 1 4 1".into())), &[]),
            )],
            "l.nhdr",
            "l.nhdr",
            "data split over several files is not supported",
        ),
        case(
            "nrrd-byte-skip-minus-one-gzip",
            vec![(
                "b.nrrd",
                nrrd_with(
                    |f| {
                        set(f, "encoding", "gzip");
                        f.push(("byte skip", "-1".into()));
                    },
                    &gzip(&u8_data(64)),
                ),
            )],
            "b.nrrd",
            "b.nrrd",
            "byte skip -1 is only meaningful for raw encoding",
        ),
        case(
            "nrrd-zero-spacing",
            vec![(
                "sp.nrrd",
                nrrd_with(|f| f.push(("spacings", "1 0 1".into())), &u8_data(64)),
            )],
            "sp.nrrd",
            "sp.nrrd",
            "spacing 0 of axis 1 must be non-zero and finite",
        ),
        // ---- raw + JSON
        case(
            "raw-missing-data-file",
            vec![("v.json", sidecar([4, 4, 4], "u8", "little"))],
            "v.raw",
            "v.raw",
            "cannot read: No such file",
        ),
        case(
            "raw-missing-sidecar",
            vec![("v.raw", u8_data(64))],
            "v.raw",
            "v.json",
            "the raw sidecar: cannot read: No such file",
        ),
        case(
            "raw-malformed-sidecar",
            vec![
                ("v.raw", u8_data(64)),
                ("v.json", b"{\"dims\": [4, 4,".to_vec()),
            ],
            "v.raw",
            "v.json",
            "malformed sidecar: EOF while parsing",
        ),
        case(
            "raw-sidecar-missing-dims",
            vec![
                ("v.raw", u8_data(64)),
                ("v.json", b"{\"dtype\": \"u8\"}".to_vec()),
            ],
            "v.raw",
            "v.json",
            "malformed sidecar: missing field `dims`",
        ),
        case(
            "raw-sidecar-negative-dims",
            vec![
                ("v.raw", u8_data(64)),
                (
                    "v.json",
                    b"{\"dims\": [4, -4, 4], \"dtype\": \"u8\"}".to_vec(),
                ),
            ],
            "v.raw",
            "v.json",
            "malformed sidecar: invalid value: integer `-4`",
        ),
        case(
            "raw-sidecar-unknown-dtype",
            vec![
                ("v.raw", u8_data(64)),
                ("v.json", sidecar([4, 4, 4], "u64", "little")),
            ],
            "v.raw",
            "v.json",
            "dtype \"u64\" is not one of",
        ),
        case(
            "raw-sidecar-bad-endian",
            vec![
                ("v.raw", u8_data(64)),
                ("v.json", sidecar([4, 4, 4], "u8", "middle")),
            ],
            "v.raw",
            "v.json",
            "endian \"middle\" is not",
        ),
        case(
            "raw-sidecar-zero-dims",
            vec![
                ("v.raw", u8_data(64)),
                ("v.json", sidecar([4, 0, 4], "u8", "little")),
            ],
            "v.raw",
            "v.json",
            "must be positive 32-bit sizes",
        ),
        case(
            "raw-sidecar-dims-overflow",
            vec![
                ("v.raw", u8_data(64)),
                (
                    "v.json",
                    sidecar([4294967295, 4294967295, 4294967295], "f32", "little"),
                ),
            ],
            "v.raw",
            "v.json",
            "overflow",
        ),
        case(
            "raw-30000-cubed-on-4k",
            vec![
                ("v.raw", vec![0; 4096]),
                ("v.json", sidecar([30000, 30000, 30000], "u16", "little")),
            ],
            "v.raw",
            "v.raw",
            "data is shorter than the sidecar says: the file holds 4096 bytes",
        ),
        case(
            "raw-data-longer-than-sidecar",
            vec![
                ("v.raw", u8_data(65)),
                ("v.json", sidecar([4, 4, 4], "u8", "little")),
            ],
            "v.raw",
            "v.raw",
            "data is longer than the sidecar says",
        ),
        case(
            "raw-sidecar-bad-spacing",
            vec![
                ("v.raw", u8_data(64)),
                (
                    "v.json",
                    b"{\"dims\": [4, 4, 4], \"spacing\": [1, -1, 1], \"dtype\": \"u8\"}".to_vec(),
                ),
            ],
            "v.raw",
            "v.json",
            "spacing [1.0, -1.0, 1.0] must be positive and finite",
        ),
        // ---- crashers found by the fuzz targets (fuzz/), kept
        case(
            "fuzz-raw-newline-in-sidecar-key",
            vec![
                ("v.raw", vec![0xff, 0xed, 0, 0, 0, 7, 1, 0x2c]),
                (
                    "v.json",
                    b"{\"dtype\": \"i16\", \"\\ndian\":nd: \"big\"}".to_vec(),
                ),
            ],
            "v.raw",
            "v.json",
            "malformed sidecar: unknown field `\\ndian`",
        ),
        // ---- any
        case(
            "unknown-extension",
            vec![("v.vol", u8_data(64))],
            "v.vol",
            "v.vol",
            "unknown volume format",
        ),
    ]
}

fn run_case(c: &Case) {
    let dir = scratch("malformed", c.name);
    for (name, bytes) in &c.files {
        let path = dir.join(name);
        std::fs::create_dir_all(path.parent().expect("parent")).expect("mkdir");
        std::fs::write(&path, bytes).expect("write case file");
    }
    let path = dir.join(c.open);
    let named = dir.join(c.names);

    // The library: an Error::File naming the file, saying what is wrong.
    match dvr::volume::load(&path) {
        Ok(loaded) => panic!("{}: accepted: {:?}", c.name, loaded.volume.dims()),
        Err(dvr::Error::File { path: p, message }) => {
            assert_eq!(p, named, "{}: names the wrong file ({message})", c.name);
            assert!(
                message.contains(c.says),
                "{}: {message:?} does not say {:?}",
                c.name,
                c.says
            );
            assert!(!message.contains('\n'), "{}: one line: {message:?}", c.name);
        }
        Err(other) => panic!("{}: not a file error: {other}", c.name),
    }

    // The CLI: one line on stderr naming the file, exit code neither 0 nor 101.
    let out = Command::new(env!("CARGO_BIN_EXE_dvr"))
        .arg("info")
        .arg(&path)
        .output()
        .expect("run dvr");
    let stderr = String::from_utf8_lossy(&out.stderr);
    let code = out.status.code();
    assert!(
        code.is_some() && code != Some(0) && code != Some(101),
        "{}: exit {code:?}, stderr {stderr}",
        c.name
    );
    assert_eq!(stderr.lines().count(), 1, "{}: one line: {stderr}", c.name);
    assert!(
        stderr.contains(&named.display().to_string()) && stderr.contains(c.says),
        "{}: {stderr}",
        c.name
    );
    assert!(out.stdout.is_empty(), "{}: nothing on stdout", c.name);
}

#[test]
fn every_malformed_input_is_refused_with_its_reason() {
    let cases = cases();
    assert!(cases.len() >= 20);
    let mut names: Vec<_> = cases.iter().map(|c| c.name).collect();
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), cases.len(), "case names are unique");
    for c in &cases {
        run_case(c);
    }
}

/// The in-memory parsers refuse the same inputs without touching the file system, and never
/// allocate more than the input justifies (checked under the fuzzers' malloc limit too).
#[test]
fn in_memory_parsers_refuse_them_too() {
    for c in cases() {
        let Some((_, bytes)) = c.files.iter().find(|(n, _)| *n == c.open) else {
            continue;
        };
        let name = Path::new(c.open);
        let result = match dvr::volume::Format::of(name) {
            Some(dvr::volume::Format::Nifti) => dvr::volume::nifti::from_bytes(bytes, name),
            Some(dvr::volume::Format::Nrrd) => dvr::volume::nrrd::from_bytes(bytes, name),
            _ => continue,
        };
        assert!(result.is_err(), "{}", c.name);
    }
}

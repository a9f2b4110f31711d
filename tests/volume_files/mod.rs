//! Writers of volume files for the format tests: NIfTI-1 (header written at nifti1.h's byte
//! offsets, independently of the library's parser), NRRD headers, raw + JSON, sample
//! encodings and gzip. Deliberately simple, so that what they write is easy to check by eye.
#![allow(dead_code)]

use std::io::Write;
use std::path::PathBuf;

use dvr::volume::raw::SampleType;

/// A fresh, empty directory under the target's scratch space.
pub fn scratch(group: &str, name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
        .join(group)
        .join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

/// `values` encoded as `t` in the given byte order (values are cast as Rust's `as` does).
pub fn encode(values: &[f64], t: SampleType, big: bool) -> Vec<u8> {
    let mut out = Vec::with_capacity(values.len() * t.size());
    for &v in values {
        let mut bytes = match t {
            SampleType::U8 => vec![v as u8],
            SampleType::I8 => (v as i8).to_le_bytes().to_vec(),
            SampleType::U16 => (v as u16).to_le_bytes().to_vec(),
            SampleType::I16 => (v as i16).to_le_bytes().to_vec(),
            SampleType::U32 => (v as u32).to_le_bytes().to_vec(),
            SampleType::I32 => (v as i32).to_le_bytes().to_vec(),
            SampleType::F32 => (v as f32).to_le_bytes().to_vec(),
            SampleType::F64 => v.to_le_bytes().to_vec(),
        };
        if big {
            bytes.reverse();
        }
        out.extend(bytes);
    }
    out
}

pub fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).expect("gzip");
    e.finish().expect("gzip")
}

/// The NIfTI datatype code of a sample type.
pub fn nifti_code(t: SampleType) -> i16 {
    match t {
        SampleType::U8 => 2,
        SampleType::I16 => 4,
        SampleType::I32 => 8,
        SampleType::F32 => 16,
        SampleType::F64 => 64,
        SampleType::I8 => 256,
        SampleType::U16 => 512,
        SampleType::U32 => 768,
    }
}

/// The fields of a NIfTI-1 header a test sets; the rest are zero.
#[derive(Clone, Debug)]
pub struct Nifti {
    pub sizeof_hdr: i32,
    pub dim: [i16; 8],
    pub datatype: i16,
    pub bitpix: i16,
    pub pixdim: [f32; 8],
    pub vox_offset: f32,
    pub scl_slope: f32,
    pub scl_inter: f32,
    pub magic: [u8; 4],
    pub big_endian: bool,
}

impl Nifti {
    pub fn new(dims: &[i16], t: SampleType) -> Self {
        let mut dim = [1i16; 8];
        dim[0] = dims.len() as i16;
        dim[1..=dims.len()].copy_from_slice(dims);
        Self {
            sizeof_hdr: 348,
            dim,
            datatype: nifti_code(t),
            bitpix: (t.size() * 8) as i16,
            pixdim: [1.0; 8],
            vox_offset: 352.0,
            scl_slope: 0.0,
            scl_inter: 0.0,
            magic: *b"n+1\0",
            big_endian: false,
        }
    }

    /// The 348 header bytes.
    pub fn header(&self) -> Vec<u8> {
        let mut b = vec![0u8; 348];
        let big = self.big_endian;
        let mut put = |at: usize, le: &[u8]| {
            let mut v = le.to_vec();
            if big {
                v.reverse();
            }
            b[at..at + v.len()].copy_from_slice(&v);
        };
        put(0, &self.sizeof_hdr.to_le_bytes());
        for (i, d) in self.dim.iter().enumerate() {
            put(40 + 2 * i, &d.to_le_bytes());
        }
        put(70, &self.datatype.to_le_bytes());
        put(72, &self.bitpix.to_le_bytes());
        for (i, p) in self.pixdim.iter().enumerate() {
            put(76 + 4 * i, &p.to_le_bytes());
        }
        put(108, &self.vox_offset.to_le_bytes());
        put(112, &self.scl_slope.to_le_bytes());
        put(116, &self.scl_inter.to_le_bytes());
        b[344..348].copy_from_slice(&self.magic);
        b
    }

    /// Header, the 4-byte extension flag, zero padding up to `vox_offset`, then `data`.
    pub fn file(&self, data: &[u8]) -> Vec<u8> {
        let mut out = self.header();
        out.extend([0u8; 4]);
        let offset = self.vox_offset.max(352.0) as usize;
        out.resize(offset.max(out.len()), 0);
        out.extend_from_slice(data);
        out
    }
}

/// The NRRD type name of a sample type (one of the spec's spellings).
pub fn nrrd_type(t: SampleType) -> &'static str {
    match t {
        SampleType::U8 => "uchar",
        SampleType::I8 => "signed char",
        SampleType::U16 => "ushort",
        SampleType::I16 => "short",
        SampleType::U32 => "unsigned int",
        SampleType::I32 => "int",
        SampleType::F32 => "float",
        SampleType::F64 => "double",
    }
}

/// A NRRD header: the magic, then `fields` as `name: value` lines, then the blank line.
pub fn nrrd_header(fields: &[(&str, String)]) -> Vec<u8> {
    let mut s = String::from("NRRD0004\n# written by the dvr tests\n");
    for (name, value) in fields {
        s.push_str(&format!("{name}: {value}\n"));
    }
    s.push('\n');
    s.into_bytes()
}

/// The usual fields of a 3-D NRRD of `t`.
pub fn nrrd_fields(
    dims: [u32; 3],
    t: SampleType,
    encoding: &str,
    big: bool,
) -> Vec<(&'static str, String)> {
    vec![
        ("type", nrrd_type(t).to_string()),
        ("dimension", "3".to_string()),
        ("sizes", format!("{} {} {}", dims[0], dims[1], dims[2])),
        ("encoding", encoding.to_string()),
        ("endian", if big { "big" } else { "little" }.to_string()),
    ]
}

/// A raw sidecar.
pub fn sidecar(dims: [u64; 3], dtype: &str, endian: &str) -> Vec<u8> {
    format!("{{\"dims\": [{}, {}, {}], \"spacing\": [1, 2, 3], \"dtype\": \"{dtype}\", \"endian\": \"{endian}\"}}", dims[0], dims[1], dims[2]).into_bytes()
}

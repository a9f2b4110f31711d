//! NIfTI-1 single files, `.nii` and `.nii.gz` (gzip is recognised by its magic, whatever the
//! extension). A hand-written parser of the 348-byte header: every field is read, in either
//! byte order (detected from `sizeof_hdr`), and tested field by field.
//!
//! What is used: `dim` (3-D, or the first volume of 4-D and higher), `datatype`, `pixdim[1..3]`
//! as spacing, `vox_offset`, and `scl_slope`/`scl_inter` where set (a slope of 0 or a non-finite
//! one means unset). Orientation (`qform`/`sform`) is not applied: the volume is shown in index
//! space, as docs/MODEL.md §1 defines. Sizes are checked against the file (or, for gzip, against what a
//! stream of its length can hold) before anything is allocated. docs/FORMATS.md has the rest.

use std::io::{BufRead, Read, Seek};
use std::path::Path;

use flate2::read::MultiGzDecoder;

use super::samples::{
    drain_gzip_tail, gzip_bound, io_error, is_gzip, open_regular_file, read_samples, seek_to, skip,
    to_voxels, voxel_bytes, ReadError, SampleType,
};
use super::{Loaded, Volume};
use crate::error::{Error, Result, Short};

/// The size of a NIfTI-1 header.
pub const HEADER_SIZE: usize = 348;

/// Every field of the NIfTI-1 header (nifti1.h), in file order, in host byte order.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// Whether the file is big-endian (detected from `sizeof_hdr`, not a field of the file).
    pub big_endian: bool,
    pub sizeof_hdr: i32,
    pub data_type: [u8; 10],
    pub db_name: [u8; 18],
    pub extents: i32,
    pub session_error: i16,
    pub regular: u8,
    pub dim_info: u8,
    pub dim: [i16; 8],
    pub intent_p1: f32,
    pub intent_p2: f32,
    pub intent_p3: f32,
    pub intent_code: i16,
    pub datatype: i16,
    pub bitpix: i16,
    pub slice_start: i16,
    pub pixdim: [f32; 8],
    pub vox_offset: f32,
    pub scl_slope: f32,
    pub scl_inter: f32,
    pub slice_end: i16,
    pub slice_code: u8,
    pub xyzt_units: u8,
    pub cal_max: f32,
    pub cal_min: f32,
    pub slice_duration: f32,
    pub toffset: f32,
    pub glmax: i32,
    pub glmin: i32,
    pub descrip: [u8; 80],
    pub aux_file: [u8; 24],
    pub qform_code: i16,
    pub sform_code: i16,
    pub quatern_b: f32,
    pub quatern_c: f32,
    pub quatern_d: f32,
    pub qoffset_x: f32,
    pub qoffset_y: f32,
    pub qoffset_z: f32,
    pub srow_x: [f32; 4],
    pub srow_y: [f32; 4],
    pub srow_z: [f32; 4],
    pub intent_name: [u8; 16],
    pub magic: [u8; 4],
}

/// Reads fields at increasing offsets in one byte order.
struct Fields<'a> {
    bytes: &'a [u8],
    at: usize,
    big: bool,
}

impl Fields<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[self.at..self.at + N]);
        self.at += N;
        out
    }

    fn word<const N: usize>(&mut self) -> [u8; N] {
        let mut w = self.take::<N>();
        if self.big {
            w.reverse();
        }
        w
    }

    fn i16(&mut self) -> i16 {
        i16::from_le_bytes(self.word())
    }

    fn i32(&mut self) -> i32 {
        i32::from_le_bytes(self.word())
    }

    fn f32(&mut self) -> f32 {
        f32::from_le_bytes(self.word())
    }

    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }

    fn i16s<const N: usize>(&mut self) -> [i16; N] {
        std::array::from_fn(|_| self.i16())
    }

    fn f32s<const N: usize>(&mut self) -> [f32; N] {
        std::array::from_fn(|_| self.f32())
    }
}

impl Header {
    /// Parses the first 348 bytes of `bytes`. The byte order is the one in which `sizeof_hdr`
    /// reads 348; the magic must be `n+1` (a single file). The message says what is wrong.
    pub fn parse(bytes: &[u8]) -> std::result::Result<Header, String> {
        if bytes.len() < HEADER_SIZE {
            return Err(format!(
                "truncated: {} bytes, a NIfTI-1 header needs {HEADER_SIZE}",
                bytes.len()
            ));
        }
        let head = [bytes[0], bytes[1], bytes[2], bytes[3]];
        let (le, be) = (i32::from_le_bytes(head), i32::from_be_bytes(head));
        let big = match (le, be) {
            (348, _) => false,
            (_, 348) => true,
            (540, _) | (_, 540) => {
                return Err("a NIfTI-2 file (sizeof_hdr 540); only NIfTI-1 is supported".into())
            }
            _ => {
                return Err(format!(
                    "not a NIfTI-1 file: sizeof_hdr is {le} (little-endian) or {be} (big-endian), expected 348"
                ))
            }
        };
        let mut f = Fields { bytes, at: 0, big };
        let header = Header {
            big_endian: big,
            sizeof_hdr: f.i32(),
            data_type: f.take(),
            db_name: f.take(),
            extents: f.i32(),
            session_error: f.i16(),
            regular: f.u8(),
            dim_info: f.u8(),
            dim: f.i16s(),
            intent_p1: f.f32(),
            intent_p2: f.f32(),
            intent_p3: f.f32(),
            intent_code: f.i16(),
            datatype: f.i16(),
            bitpix: f.i16(),
            slice_start: f.i16(),
            pixdim: f.f32s(),
            vox_offset: f.f32(),
            scl_slope: f.f32(),
            scl_inter: f.f32(),
            slice_end: f.i16(),
            slice_code: f.u8(),
            xyzt_units: f.u8(),
            cal_max: f.f32(),
            cal_min: f.f32(),
            slice_duration: f.f32(),
            toffset: f.f32(),
            glmax: f.i32(),
            glmin: f.i32(),
            descrip: f.take(),
            aux_file: f.take(),
            qform_code: f.i16(),
            sform_code: f.i16(),
            quatern_b: f.f32(),
            quatern_c: f.f32(),
            quatern_d: f.f32(),
            qoffset_x: f.f32(),
            qoffset_y: f.f32(),
            qoffset_z: f.f32(),
            srow_x: f.f32s(),
            srow_y: f.f32s(),
            srow_z: f.f32s(),
            intent_name: f.take(),
            magic: f.take(),
        };
        debug_assert_eq!(f.at, HEADER_SIZE);
        match &header.magic {
            b"n+1\0" => Ok(header),
            b"ni1\0" => Err(
                "the header of a two-file NIfTI pair (magic \"ni1\", .hdr/.img); only single-file .nii/.nii.gz is supported"
                    .into(),
            ),
            other => Err(format!(
                "not a NIfTI-1 file: magic is {:?}, expected \"n+1\"",
                String::from_utf8_lossy(other)
            )),
        }
    }

    /// The sample type of `datatype`, or a message naming the unsupported one.
    pub fn sample_type(&self) -> std::result::Result<SampleType, String> {
        Ok(match self.datatype {
            2 => SampleType::U8,
            4 => SampleType::I16,
            8 => SampleType::I32,
            16 => SampleType::F32,
            64 => SampleType::F64,
            256 => SampleType::I8,
            512 => SampleType::U16,
            768 => SampleType::U32,
            code => {
                return Err(format!(
                    "datatype {code} ({}) is not supported; supported are uint8, int8, uint16, int16, uint32, int32, float32 and float64",
                    datatype_name(code)
                ))
            }
        })
    }
}

/// The name nifti1.h gives a datatype code.
pub fn datatype_name(code: i16) -> &'static str {
    match code {
        0 => "unknown",
        1 => "binary",
        2 => "uint8",
        4 => "int16",
        8 => "int32",
        16 => "float32",
        32 => "complex64",
        64 => "float64",
        128 => "RGB24",
        256 => "int8",
        512 => "uint16",
        768 => "uint32",
        1024 => "int64",
        1280 => "uint64",
        1536 => "float128",
        1792 => "complex128",
        2048 => "complex256",
        2304 => "RGBA32",
        _ => "not a NIfTI datatype",
    }
}

/// What the header says to read.
struct Plan {
    sample: SampleType,
    datatype: i16,
    dims: [u32; 3],
    spacing: [f64; 3],
    count: usize,
    offset: u64,
    /// Bytes of the first (or only) volume.
    first_bytes: u64,
    /// Bytes of all volumes.
    total_bytes: u64,
    scaling: Option<(f64, f64)>,
}

impl Plan {
    fn of(h: &Header, path: &Path, warnings: &mut Vec<String>) -> Result<Plan> {
        let sample = h.sample_type().map_err(|m| Error::file(path, m))?;
        let rank = h.dim[0];
        if !(1..=7).contains(&rank) {
            return Err(Error::file(
                path,
                format!("dim[0] is {rank}; the number of dimensions must be 1 to 7"),
            ));
        }
        let rank = rank as usize;
        let mut sizes = [1u64; 7];
        for i in 1..=rank {
            let d = h.dim[i];
            if d <= 0 {
                return Err(Error::file(
                    path,
                    format!("dim[{i}] is {d}; sizes must be positive"),
                ));
            }
            sizes[i - 1] = d as u64;
        }
        let describe = || {
            format!(
                "dims {:?} of {}",
                &h.dim[1..=rank],
                datatype_name(h.datatype)
            )
        };
        let (count, first_bytes) = voxel_bytes(&sizes[..3], sample)
            .ok_or_else(|| Error::file(path, format!("{} overflow", describe())))?;
        let (_, total_bytes) = voxel_bytes(&sizes, sample)
            .ok_or_else(|| Error::file(path, format!("{} overflow", describe())))?;
        let volumes: u64 = sizes[3..].iter().product();
        if volumes > 1 {
            warnings.push(format!(
                "{}: a {rank}-D file of {volumes} volumes; using the first",
                path.display()
            ));
        }
        let v = h.vox_offset;
        let shown = Short(f64::from(v));
        if !v.is_finite() || v < 0.0 || v.fract() != 0.0 {
            return Err(Error::file(
                path,
                format!("vox_offset {shown} is not a non-negative whole number of bytes"),
            ));
        }
        // Past 2^62 bytes no file reaches, and `as u64` would saturate to a made-up offset.
        if f64::from(v) > (1u64 << 62) as f64 {
            return Err(Error::file(
                path,
                format!("vox_offset {shown} lies past the end of any file"),
            ));
        }
        // nibabel's reading of 0 in a single file: the data follows the header and the 4-byte
        // extension flag.
        let offset = if v == 0.0 { 352 } else { v as u64 };
        if offset < HEADER_SIZE as u64 {
            return Err(Error::file(
                path,
                format!("vox_offset {shown} lies inside the {HEADER_SIZE}-byte header"),
            ));
        }
        let mut spacing = [1.0f64; 3];
        for (axis, s) in spacing.iter_mut().enumerate().take(rank.min(3)) {
            let p = decimal(h.pixdim[axis + 1]);
            if p.is_finite() && p != 0.0 {
                *s = p.abs();
            } else {
                warnings.push(format!(
                    "{}: pixdim[{}] is {p}; using spacing 1",
                    path.display(),
                    axis + 1
                ));
            }
        }
        let slope = decimal(h.scl_slope);
        let inter = decimal(h.scl_inter);
        let scaling = if slope.is_finite() && slope != 0.0 {
            let inter = if inter.is_finite() { inter } else { 0.0 };
            (slope != 1.0 || inter != 0.0).then_some((slope, inter))
        } else {
            None
        };
        Ok(Plan {
            sample,
            datatype: h.datatype,
            dims: [sizes[0] as u32, sizes[1] as u32, sizes[2] as u32],
            spacing,
            count,
            offset,
            first_bytes,
            total_bytes,
            scaling,
        })
    }

    fn describe(&self) -> String {
        format!(
            "dims {:?} of {} from offset {}",
            self.dims,
            datatype_name(self.datatype),
            self.offset
        )
    }
}

/// Reads a `.nii` or `.nii.gz` file.
pub fn read(path: &Path) -> Result<Loaded> {
    let (file, len) = open_regular_file(path)?;
    read_from(std::io::BufReader::new(file), len, path)
}

/// The header of a `.nii` or `.nii.gz` file (decompressing only its first 348 bytes),
/// checked as reading checks it, without the data.
pub fn probe(path: &Path) -> Result<super::Probe> {
    let (file, _) = open_regular_file(path)?;
    let mut reader = std::io::BufReader::new(file);
    let gzip = is_gzip(&mut reader).map_err(|e| io_error(path, &e, false))?;
    let mut head = [0u8; HEADER_SIZE];
    let got = if gzip {
        read_full(&mut MultiGzDecoder::new(reader), &mut head)
    } else {
        read_full(&mut reader, &mut head)
    }
    .map_err(|e| io_error(path, &e, gzip))?;
    let header = Header::parse(&head[..got]).map_err(|m| Error::file(path, m))?;
    let plan = Plan::of(&header, path, &mut Vec::new())?;
    Ok(super::Probe {
        dims: plan.dims,
        stored: plan.sample,
        scaling: plan.scaling,
        files: vec![path.to_path_buf()],
    })
}

/// Reads a NIfTI-1 file from memory (plain or gzip); `name` is the file name errors and
/// warnings carry. The parser behind [`read`], for tests and fuzzing.
pub fn from_bytes(bytes: &[u8], name: &Path) -> Result<Loaded> {
    read_from(std::io::Cursor::new(bytes), bytes.len() as u64, name)
}

fn read_from<R: BufRead + Seek>(mut reader: R, len: u64, path: &Path) -> Result<Loaded> {
    let mut warnings = Vec::new();
    let gzip = is_gzip(&mut reader).map_err(|e| io_error(path, &e, false))?;
    let (plan, samples) = if gzip {
        let mut stream = MultiGzDecoder::new(reader);
        let mut head = [0u8; HEADER_SIZE];
        let got = read_full(&mut stream, &mut head).map_err(|e| io_error(path, &e, true))?;
        if got < HEADER_SIZE {
            return Err(Error::file(
                path,
                format!(
                    "truncated: {got} bytes after decompression, a NIfTI-1 header needs {HEADER_SIZE}"
                ),
            ));
        }
        let header = Header::parse(&head).map_err(|m| Error::file(path, m))?;
        let plan = Plan::of(&header, path, &mut warnings)?;
        let needed = plan.offset.saturating_add(plan.first_bytes);
        let bound = gzip_bound(len);
        if needed > bound {
            return Err(Error::file(
                path,
                format!(
                    "the header claims {needed} bytes ({}), more than a {len}-byte gzip file can hold ({bound} at most)",
                    plan.describe()
                ),
            ));
        }
        let gap = plan.offset - HEADER_SIZE as u64;
        let skipped = skip(&mut stream, gap).map_err(|e| io_error(path, &e, true))?;
        if skipped < gap {
            return Err(ReadError::Short {
                got: HEADER_SIZE as u64 + skipped,
            }
            .into_error(path, needed, true));
        }
        let samples = read_samples(
            &mut stream,
            plan.sample,
            header.big_endian,
            plan.count,
            false,
        )
        .map_err(|e| match e {
            ReadError::Short { got } => ReadError::Short {
                got: got + plan.offset,
            },
            other => other,
        })
        .map_err(|e| e.into_error(path, needed, true))?;
        drain_gzip_tail(&mut stream).map_err(|e| io_error(path, &e, true))?;
        (plan, samples)
    } else {
        let mut head = [0u8; HEADER_SIZE];
        let got = read_full(&mut reader, &mut head).map_err(|e| io_error(path, &e, false))?;
        let header = Header::parse(&head[..got]).map_err(|m| Error::file(path, m))?;
        let plan = Plan::of(&header, path, &mut warnings)?;
        let needed = plan.offset.saturating_add(plan.total_bytes);
        if needed > len {
            return Err(Error::file(
                path,
                format!(
                    "data is shorter than the header says: the file holds {len} bytes, {} need {needed}",
                    plan.describe()
                ),
            ));
        }
        seek_to(&mut reader, plan.offset).map_err(|e| io_error(path, &e, false))?;
        let samples = read_samples(
            &mut reader,
            plan.sample,
            header.big_endian,
            plan.count,
            true,
        )
        .map_err(|e| e.into_error(path, plan.first_bytes, false))?;
        (plan, samples)
    };
    let (data, origin) = to_voxels(samples, plan.scaling, path, &mut warnings);
    let volume = Volume::with_origin(plan.dims, plan.spacing, data, origin)
        .map_err(|e| Error::file(path, e))?;
    Ok(Loaded {
        volume,
        warnings,
        format: "NIfTI-1",
        file_type: plan.sample,
        scaling: plan.scaling,
    })
}

/// The f64 nearest the shortest decimal that reads back as `x` (f32 `0.8` is 0.8, not
/// 0.800000011920929): headers are written from decimals, and messages show them so.
fn decimal(x: f32) -> f64 {
    if x.is_finite() {
        x.to_string().parse().unwrap_or(f64::from(x))
    } else {
        f64::from(x)
    }
}

/// Reads until `buf` is full or the stream ends; returns how much was read.
fn read_full<R: Read>(reader: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match reader.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The numeric fields of [`every_field`], through `put(offset, little-endian bytes)`.
    fn numbers(put: &mut impl FnMut(usize, &[u8])) {
        put(0, &348i32.to_le_bytes());
        put(32, &16384i32.to_le_bytes()); // extents
        put(36, &(-7i16).to_le_bytes()); // session_error
        for i in 0..8 {
            put(40 + 2 * i, &(i as i16 + 3).to_le_bytes()); // dim
        }
        put(56, &1.5f32.to_le_bytes());
        put(60, &2.5f32.to_le_bytes());
        put(64, &3.5f32.to_le_bytes());
        put(68, &1002i16.to_le_bytes()); // intent_code
        put(70, &512i16.to_le_bytes()); // datatype
        put(72, &16i16.to_le_bytes()); // bitpix
        put(74, &4i16.to_le_bytes()); // slice_start
        for i in 0..8 {
            put(76 + 4 * i, &(i as f32 * 0.25 - 1.0).to_le_bytes()); // pixdim
        }
        put(108, &352.0f32.to_le_bytes());
        put(112, &2.0f32.to_le_bytes());
        put(116, &(-1024.0f32).to_le_bytes());
        put(120, &9i16.to_le_bytes()); // slice_end
        put(124, &99.0f32.to_le_bytes()); // cal_max
        put(128, &(-9.0f32).to_le_bytes()); // cal_min
        put(132, &0.125f32.to_le_bytes()); // slice_duration
        put(136, &6.0f32.to_le_bytes()); // toffset
        put(140, &1234i32.to_le_bytes()); // glmax
        put(144, &(-4321i32).to_le_bytes()); // glmin
        put(252, &1i16.to_le_bytes()); // qform_code
        put(254, &2i16.to_le_bytes()); // sform_code
        for (i, v) in [0.1f32, 0.2, 0.3, 10.0, 20.0, 30.0].iter().enumerate() {
            put(256 + 4 * i, &v.to_le_bytes()); // quatern_b..qoffset_z
        }
        for i in 0..12 {
            put(280 + 4 * i, &(i as f32 + 100.0).to_le_bytes()); // srow_x, srow_y, srow_z
        }
    }

    /// A header with a distinct value in every field, written at nifti1.h's offsets.
    fn every_field(big: bool) -> Vec<u8> {
        let mut b = vec![0u8; HEADER_SIZE];
        let mut put = |at: usize, bytes: &[u8]| {
            let mut v = bytes.to_vec();
            if big {
                v.reverse();
            }
            b[at..at + v.len()].copy_from_slice(&v);
        };
        numbers(&mut put);
        // Byte fields are the same in either order.
        b[4..14].copy_from_slice(b"dtype_abc\0");
        b[14..32].copy_from_slice(b"db_name_0123456789");
        b[38] = b'r';
        b[39] = 0x39; // dim_info
        b[122] = 3; // slice_code
        b[123] = 10; // xyzt_units
        b[148..148 + 11].copy_from_slice(b"description");
        b[228..228 + 8].copy_from_slice(b"aux_file");
        b[328..328 + 11].copy_from_slice(b"intent_name");
        b[344..348].copy_from_slice(b"n+1\0");
        b
    }

    fn check_every_field(h: &Header, big: bool) {
        assert_eq!(h.big_endian, big);
        assert_eq!(h.sizeof_hdr, 348);
        assert_eq!(&h.data_type, b"dtype_abc\0");
        assert_eq!(&h.db_name, b"db_name_0123456789");
        assert_eq!(h.extents, 16384);
        assert_eq!(h.session_error, -7);
        assert_eq!(h.regular, b'r');
        assert_eq!(h.dim_info, 0x39);
        assert_eq!(h.dim, [3, 4, 5, 6, 7, 8, 9, 10]);
        assert_eq!((h.intent_p1, h.intent_p2, h.intent_p3), (1.5, 2.5, 3.5));
        assert_eq!(h.intent_code, 1002);
        assert_eq!(h.datatype, 512);
        assert_eq!(h.bitpix, 16);
        assert_eq!(h.slice_start, 4);
        assert_eq!(h.pixdim, [-1.0, -0.75, -0.5, -0.25, 0.0, 0.25, 0.5, 0.75]);
        assert_eq!(h.vox_offset, 352.0);
        assert_eq!(h.scl_slope, 2.0);
        assert_eq!(h.scl_inter, -1024.0);
        assert_eq!(h.slice_end, 9);
        assert_eq!(h.slice_code, 3);
        assert_eq!(h.xyzt_units, 10);
        assert_eq!(h.cal_max, 99.0);
        assert_eq!(h.cal_min, -9.0);
        assert_eq!(h.slice_duration, 0.125);
        assert_eq!(h.toffset, 6.0);
        assert_eq!(h.glmax, 1234);
        assert_eq!(h.glmin, -4321);
        assert_eq!(&h.descrip[..12], b"description\0");
        assert!(h.descrip[11..].iter().all(|&c| c == 0));
        assert_eq!(&h.aux_file[..9], b"aux_file\0");
        assert_eq!(h.qform_code, 1);
        assert_eq!(h.sform_code, 2);
        assert_eq!([h.quatern_b, h.quatern_c, h.quatern_d], [0.1, 0.2, 0.3]);
        assert_eq!([h.qoffset_x, h.qoffset_y, h.qoffset_z], [10.0, 20.0, 30.0]);
        assert_eq!(h.srow_x, [100.0, 101.0, 102.0, 103.0]);
        assert_eq!(h.srow_y, [104.0, 105.0, 106.0, 107.0]);
        assert_eq!(h.srow_z, [108.0, 109.0, 110.0, 111.0]);
        assert_eq!(&h.intent_name[..12], b"intent_name\0");
        assert_eq!(&h.magic, b"n+1\0");
    }

    #[test]
    fn every_field_little_endian() {
        let h = Header::parse(&every_field(false)).expect("parse");
        check_every_field(&h, false);
    }

    #[test]
    fn every_field_big_endian() {
        let h = Header::parse(&every_field(true)).expect("parse");
        check_every_field(&h, true);
    }

    #[test]
    fn header_errors_say_what_is_wrong() {
        let mut b = every_field(false);
        assert!(Header::parse(&b[..100]).unwrap_err().contains("truncated"));
        b[344..348].copy_from_slice(b"ni1\0");
        assert!(Header::parse(&b).unwrap_err().contains("two-file"));
        b[344..348].copy_from_slice(b"xyz\0");
        assert!(Header::parse(&b).unwrap_err().contains("magic"));
        b[0..4].copy_from_slice(&540i32.to_le_bytes());
        assert!(Header::parse(&b).unwrap_err().contains("NIfTI-2"));
        b[0..4].copy_from_slice(&1i32.to_le_bytes());
        assert!(Header::parse(&b).unwrap_err().contains("sizeof_hdr"));
    }

    #[test]
    fn datatypes_map_and_unknown_ones_are_named() {
        let mut h = Header::parse(&every_field(false)).expect("parse");
        for (code, t) in [
            (2, SampleType::U8),
            (256, SampleType::I8),
            (512, SampleType::U16),
            (4, SampleType::I16),
            (768, SampleType::U32),
            (8, SampleType::I32),
            (16, SampleType::F32),
            (64, SampleType::F64),
        ] {
            h.datatype = code;
            assert_eq!(h.sample_type(), Ok(t));
        }
        h.datatype = 1024;
        assert!(h.sample_type().unwrap_err().contains("1024 (int64)"));
        h.datatype = 32;
        assert!(h.sample_type().unwrap_err().contains("complex64"));
    }
}

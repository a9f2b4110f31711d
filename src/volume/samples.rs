//! What every volume reader shares: the sample types files store ([`SampleType`]), bounded
//! reading of samples from a byte stream, the mapping of stored samples to the GPU's voxel
//! types (with `scl_slope`/`scl_inter`-style scaling and the non-finite policy), and gzip with
//! a decompressed size bounded by the header's claim. docs/FORMATS.md describes the mapping.

use std::io::{BufRead, Read, Seek, SeekFrom};
use std::path::Path;

use super::VoxelData;
use crate::error::{Error, Result};

/// A sample type as files store it. Only [`VoxelData`]'s four types reach the GPU; the others
/// are mapped on reading (see the rules in docs/FORMATS.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SampleType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl SampleType {
    /// Every supported type, in the order of their names' conventional listing.
    pub const ALL: [SampleType; 8] = [
        Self::U8,
        Self::I8,
        Self::U16,
        Self::I16,
        Self::U32,
        Self::I32,
        Self::F32,
        Self::F64,
    ];

    /// Bytes per sample.
    pub fn size(self) -> usize {
        match self {
            Self::U8 | Self::I8 => 1,
            Self::U16 | Self::I16 => 2,
            Self::U32 | Self::I32 | Self::F32 => 4,
            Self::F64 => 8,
        }
    }

    /// The short name used in sidecars and messages: `u8`, `i8`, `u16`, `i16`, `u32`, `i32`,
    /// `f32`, `f64`.
    pub fn name(self) -> &'static str {
        match self {
            Self::U8 => "u8",
            Self::I8 => "i8",
            Self::U16 => "u16",
            Self::I16 => "i16",
            Self::U32 => "u32",
            Self::I32 => "i32",
            Self::F32 => "f32",
            Self::F64 => "f64",
        }
    }

    /// The type of a short name (the inverse of [`SampleType::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Whether the type is an integer type.
    pub fn is_integer(self) -> bool {
        !matches!(self, Self::F32 | Self::F64)
    }
}

impl std::fmt::Display for SampleType {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// `text` with control characters escaped (`\n`, `\u{1b}`, ...), so that a message quoting
/// untrusted text stays one line.
pub(crate) fn one_line(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_control() {
                c.escape_default().collect()
            } else {
                c.to_string()
            }
        })
        .collect()
}

/// The largest ratio of decompressed to compressed size deflate can reach (258-byte matches in
/// two bits each). A gzip stream of `n` bytes cannot decompress to more than `n * 1032` bytes,
/// so a header whose claim exceeds that is refused before anything is read.
pub const MAX_DEFLATE_RATIO: u64 = 1032;

/// `path` opened for reading and its length; it must be a regular file (not a directory,
/// FIFO or device: those could block or never end; [`crate::input`]).
pub(crate) fn open_regular_file(path: &Path) -> Result<(std::fs::File, u64)> {
    crate::input::open_regular(path).map_err(|why| Error::file(path, format!("cannot read: {why}")))
}

/// The voxel count and byte size of `dims` of `sample`, or `None` where they overflow.
pub(crate) fn voxel_bytes(dims: &[u64], sample: SampleType) -> Option<(usize, u64)> {
    let count = dims.iter().try_fold(1u64, |acc, &d| acc.checked_mul(d))?;
    let bytes = count.checked_mul(sample.size() as u64)?;
    Some((usize::try_from(count).ok()?, bytes))
}

/// Whether a stream starts with the gzip magic (without consuming it).
pub(crate) fn is_gzip<R: BufRead>(reader: &mut R) -> std::io::Result<bool> {
    let head = reader.fill_buf()?;
    Ok(head.len() >= 2 && head[0] == 0x1f && head[1] == 0x8b)
}

/// The most decompressed bytes a gzip stream of `compressed` bytes can hold.
pub(crate) fn gzip_bound(compressed: u64) -> u64 {
    compressed.saturating_mul(MAX_DEFLATE_RATIO)
}

/// Skips `n` bytes of a stream (a decompressed one, which cannot seek). Returns how many
/// were there.
pub(crate) fn skip<R: Read>(reader: &mut R, n: u64) -> std::io::Result<u64> {
    std::io::copy(&mut reader.take(n), &mut std::io::sink())
}

/// Reads on past the data a little (at most 64 KiB) so that a gzip stream that ends right
/// after the data has its CRC and length checked. Data beyond that is not read.
pub(crate) fn drain_gzip_tail<R: Read>(reader: &mut R) -> std::io::Result<()> {
    skip(reader, 1 << 16).map(|_| ())
}

/// Skips `lines` newline-terminated lines of a buffered stream. Returns false at end of stream.
pub(crate) fn skip_lines<R: BufRead>(reader: &mut R, lines: u64) -> std::io::Result<bool> {
    for _ in 0..lines {
        loop {
            let buf = match reader.fill_buf() {
                Ok(buf) => buf,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(e),
            };
            if buf.is_empty() {
                return Ok(false);
            }
            match buf.iter().position(|&b| b == b'\n') {
                Some(i) => {
                    reader.consume(i + 1);
                    break;
                }
                None => {
                    let n = buf.len();
                    reader.consume(n);
                }
            }
        }
    }
    Ok(true)
}

/// Seeks a plain stream to `offset`.
pub(crate) fn seek_to<R: Seek>(reader: &mut R, offset: u64) -> std::io::Result<()> {
    reader.seek(SeekFrom::Start(offset)).map(|_| ())
}

/// Samples at the type the file stores, in memory order.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Samples {
    U8(Vec<u8>),
    I8(Vec<i8>),
    U16(Vec<u16>),
    I16(Vec<i16>),
    U32(Vec<u32>),
    I32(Vec<i32>),
    F32(Vec<f32>),
    F64(Vec<f64>),
}

/// Why samples could not be read.
#[derive(Debug)]
pub(crate) enum ReadError {
    /// The stream ended after `got` bytes.
    Short { got: u64 },
    /// The stream failed (for gzip: a corrupt stream).
    Io(std::io::Error),
}

impl ReadError {
    /// The one-line error for `path`, whose data should have held `expected` bytes.
    pub(crate) fn into_error(self, path: &Path, expected: u64, gzip: bool) -> Error {
        match self {
            Self::Short { got } => Error::file(
                path,
                format!(
                    "data is shorter than the header says: {got} bytes{}, {expected} expected",
                    if gzip { " after decompression" } else { "" }
                ),
            ),
            Self::Io(e) => io_error(path, &e, gzip),
        }
    }
}

/// The one-line error of a failed read; for gzip streams, a corrupt or truncated stream.
pub(crate) fn io_error(path: &Path, error: &std::io::Error, gzip: bool) -> Error {
    if gzip {
        Error::file(path, format!("corrupt or truncated gzip stream: {error}"))
    } else {
        Error::file(path, format!("cannot read: {error}"))
    }
}

/// Reads `count` samples of `sample` from `reader`.
///
/// With `preallocate` the whole output is allocated at once (for plain files whose size was
/// checked against the claim); without it (gzip streams, whose decompressed size is only
/// bounded) the output grows as data arrives and never beyond `count`, so memory follows what
/// the stream actually holds.
pub(crate) fn read_samples<R: Read>(
    mut reader: R,
    sample: SampleType,
    big_endian: bool,
    count: usize,
    preallocate: bool,
) -> std::result::Result<Samples, ReadError> {
    let r = &mut reader;
    let (b, p) = (big_endian, preallocate);
    Ok(match sample {
        SampleType::U8 => Samples::U8(read_vec(
            r,
            count,
            p,
            b,
            u8::from_le_bytes,
            u8::from_be_bytes,
        )?),
        SampleType::I8 => Samples::I8(read_vec(
            r,
            count,
            p,
            b,
            i8::from_le_bytes,
            i8::from_be_bytes,
        )?),
        SampleType::U16 => Samples::U16(read_vec(
            r,
            count,
            p,
            b,
            u16::from_le_bytes,
            u16::from_be_bytes,
        )?),
        SampleType::I16 => Samples::I16(read_vec(
            r,
            count,
            p,
            b,
            i16::from_le_bytes,
            i16::from_be_bytes,
        )?),
        SampleType::U32 => Samples::U32(read_vec(
            r,
            count,
            p,
            b,
            u32::from_le_bytes,
            u32::from_be_bytes,
        )?),
        SampleType::I32 => Samples::I32(read_vec(
            r,
            count,
            p,
            b,
            i32::from_le_bytes,
            i32::from_be_bytes,
        )?),
        SampleType::F32 => Samples::F32(read_vec(
            r,
            count,
            p,
            b,
            f32::from_le_bytes,
            f32::from_be_bytes,
        )?),
        SampleType::F64 => Samples::F64(read_vec(
            r,
            count,
            p,
            b,
            f64::from_le_bytes,
            f64::from_be_bytes,
        )?),
    })
}

fn read_vec<R: Read, T, const N: usize>(
    reader: &mut R,
    count: usize,
    preallocate: bool,
    big_endian: bool,
    from_le: fn([u8; N]) -> T,
    from_be: fn([u8; N]) -> T,
) -> std::result::Result<Vec<T>, ReadError> {
    const CHUNK: usize = 1 << 16; // a multiple of every sample size
    const FIRST: usize = 1 << 20; // samples allocated up front for a stream of unknown length
    let decode = if big_endian { from_be } else { from_le };
    let mut out: Vec<T> = Vec::with_capacity(if preallocate { count } else { count.min(FIRST) });
    let mut buf = vec![0u8; CHUNK.min(count.saturating_mul(N)).max(N)];
    let mut pending = 0usize;
    while out.len() < count {
        let want = (count - out.len()).saturating_mul(N).min(buf.len());
        let n = match reader.read(&mut buf[pending..want]) {
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(ReadError::Io(e)),
        };
        if n == 0 {
            return Err(ReadError::Short {
                got: (out.len() * N + pending) as u64,
            });
        }
        pending += n;
        let whole = pending / N;
        if out.capacity() - out.len() < whole {
            // Grow geometrically, but never past the claim.
            let grow = out.len().max(whole).min(count - out.len());
            out.reserve_exact(grow);
        }
        out.extend(buf[..whole * N].chunks_exact(N).map(|c| {
            let mut w = [0u8; N];
            w.copy_from_slice(c);
            decode(w)
        }));
        buf.copy_within(whole * N..pending, 0);
        pending -= whole * N;
    }
    Ok(out)
}

/// Maps stored samples to the GPU's voxel types, applying `scaling = (slope, inter)` (raw value
/// `slope * v + inter`) where given. The rules (docs/FORMATS.md):
///
/// - u8, u16, i16 and f32 without scaling keep their type; i8 becomes i16.
/// - Integer samples with integral scaling stay integers: stored in the source's own GPU type
///   where every value fits, else u16, else i16, else f32 (exact up to 2^24 in magnitude; a
///   warning counts the voxels beyond).
/// - Other scaling, and f64, give f32.
/// - f32 values computed here (f64 samples, scaled samples, wide integers) whose range lies
///   more than [`FAR_FROM_ORIGIN`] of its widths from zero are stored relative to the
///   range's middle, the returned origin (raw value = stored + origin): f32 then keeps
///   their differences, where rounding the values themselves would make 1e12 + [0, 1] one
///   number. Elsewhere the origin is 0.
/// - NaN and infinite values (and f64 values beyond f32's range) are replaced by the smallest
///   finite value of the data, the low end of the default window; a warning counts them.
pub(crate) fn to_voxels(
    samples: Samples,
    scaling: Option<(f64, f64)>,
    path: &Path,
    warnings: &mut Vec<String>,
) -> (VoxelData, f64) {
    let (slope, inter) = scaling.unwrap_or((1.0, 0.0));
    let identity = slope == 1.0 && inter == 0.0;
    // Integral scaling of integer data keeps integers; |slope| and |inter| below 2^53 keep the
    // arithmetic below exact in i128.
    let integral = slope.fract() == 0.0
        && inter.fract() == 0.0
        && slope.abs() < 9.0e15
        && inter.abs() < 9.0e15;
    let (slope_i, inter_i) = (slope as i128, inter as i128);
    let data = match samples {
        Samples::U8(v) if identity => (VoxelData::U8(v), 0.0),
        Samples::U16(v) if identity => (VoxelData::U16(v), 0.0),
        Samples::I16(v) if identity => (VoxelData::I16(v), 0.0),
        Samples::F32(v) if identity => (VoxelData::F32(v), 0.0),
        Samples::U8(v) if integral => integers(&v, Natural::U8, slope_i, inter_i, path, warnings),
        Samples::I8(v) if integral => integers(&v, Natural::I16, slope_i, inter_i, path, warnings),
        Samples::U16(v) if integral => integers(&v, Natural::U16, slope_i, inter_i, path, warnings),
        Samples::I16(v) if integral => integers(&v, Natural::I16, slope_i, inter_i, path, warnings),
        Samples::U32(v) if integral => {
            integers(&v, Natural::None, slope_i, inter_i, path, warnings)
        }
        Samples::I32(v) if integral => {
            integers(&v, Natural::None, slope_i, inter_i, path, warnings)
        }
        Samples::U8(v) => floats(&v, slope, inter),
        Samples::I8(v) => floats(&v, slope, inter),
        Samples::U16(v) => floats(&v, slope, inter),
        Samples::I16(v) => floats(&v, slope, inter),
        Samples::U32(v) => floats(&v, slope, inter),
        Samples::I32(v) => floats(&v, slope, inter),
        Samples::F32(v) => floats(&v, slope, inter),
        Samples::F64(v) => floats(&v, slope, inter),
    };
    match data {
        (VoxelData::F32(mut v), origin) => {
            replace_non_finite(&mut v, path, warnings);
            (VoxelData::F32(v), origin)
        }
        other => other,
    }
}

/// How many widths of its range from zero f32 values may lie before they are stored
/// relative to an origin (docs/FORMATS.md, "Data far from zero"): at 256, f32 keeps the range
/// to 2^-16 (a 16-bit quantum) without one.
pub const FAR_FROM_ORIGIN: f64 = 256.0;

/// The origin of values in `[lo, hi]` ([`to_voxels`]): the middle where the range is far
/// from zero, else 0 (also where no value is finite, `lo > hi`).
fn origin_of(lo: f64, hi: f64) -> f64 {
    let middle = 0.5 * lo + 0.5 * hi;
    if lo <= hi && lo.abs().max(hi.abs()) > FAR_FROM_ORIGIN * (hi - lo) && middle.is_finite() {
        middle
    } else {
        0.0
    }
}

/// The GPU type an integer source prefers when its values fit.
#[derive(Clone, Copy, PartialEq)]
enum Natural {
    U8,
    U16,
    I16,
    None,
}

fn integers<T: Copy + Into<i64>>(
    v: &[T],
    natural: Natural,
    slope: i128,
    inter: i128,
    path: &Path,
    warnings: &mut Vec<String>,
) -> (VoxelData, f64) {
    let scaled = |x: T| i128::from(x.into()) * slope + inter;
    let (lo, hi) = v.iter().fold((i128::MAX, i128::MIN), |(lo, hi), &x| {
        let y = scaled(x);
        (lo.min(y), hi.max(y))
    });
    let fits = |min: i128, max: i128| v.is_empty() || (lo >= min && hi <= max);
    let u8_ok = natural == Natural::U8 && fits(0, 255);
    let i16_first = natural == Natural::I16 && fits(-32768, 32767);
    if u8_ok {
        (
            VoxelData::U8(v.iter().map(|&x| scaled(x) as u8).collect()),
            0.0,
        )
    } else if i16_first {
        (
            VoxelData::I16(v.iter().map(|&x| scaled(x) as i16).collect()),
            0.0,
        )
    } else if fits(0, 65535) {
        (
            VoxelData::U16(v.iter().map(|&x| scaled(x) as u16).collect()),
            0.0,
        )
    } else if fits(-32768, 32767) {
        (
            VoxelData::I16(v.iter().map(|&x| scaled(x) as i16).collect()),
            0.0,
        )
    } else {
        // An integral origin keeps the stored values integers, exact up to 2^24.
        let origin = origin_of(lo as f64, hi as f64).round() as i128;
        const EXACT: i128 = 1 << 24;
        let inexact = v
            .iter()
            .filter(|&&x| (scaled(x) - origin).abs() > EXACT)
            .count();
        if inexact > 0 {
            warnings.push(format!(
                "{}: {inexact} of {} voxels differ from {origin} by more than 2^24 and were rounded to the nearest f32",
                path.display(),
                v.len()
            ));
        }
        let stored = v.iter().map(|&x| (scaled(x) - origin) as f32).collect();
        (VoxelData::F32(stored), origin as f64)
    }
}

fn floats<T: Copy + Into<f64>>(v: &[T], slope: f64, inter: f64) -> (VoxelData, f64) {
    let raw = |x: T| x.into() * slope + inter;
    let (lo, hi) = v
        .iter()
        .map(|&x| raw(x))
        .filter(|y| y.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
            (lo.min(y), hi.max(y))
        });
    let origin = origin_of(lo, hi);
    let stored = v.iter().map(|&x| (raw(x) - origin) as f32).collect();
    (VoxelData::F32(stored), origin)
}

/// The non-finite policy: NaN and +-Inf become the smallest finite value (0 where there is
/// none), which is the low end of the default window, so they map to `s = 0`.
fn replace_non_finite(v: &mut [f32], path: &Path, warnings: &mut Vec<String>) {
    let bad = v.iter().filter(|x| !x.is_finite()).count();
    if bad == 0 {
        return;
    }
    let low = v
        .iter()
        .copied()
        .filter(|x| x.is_finite())
        .fold(f32::INFINITY, f32::min);
    let low = if low.is_finite() { low } else { 0.0 };
    for x in v.iter_mut().filter(|x| !x.is_finite()) {
        *x = low;
    }
    warnings.push(format!(
        "{}: {bad} of {} voxels are NaN or infinite (or beyond f32's range); they were set to the data's smallest finite value {low}, the low end of the default window",
        path.display(),
        v.len()
    ));
}

#[cfg(test)]
mod tests {
    use super::*;

    fn convert(samples: Samples, scaling: Option<(f64, f64)>) -> (VoxelData, Vec<String>) {
        let (data, origin) = convert_with_origin(samples, scaling);
        assert_eq!(origin, 0.0, "these values lie near zero");
        data
    }

    fn convert_with_origin(
        samples: Samples,
        scaling: Option<(f64, f64)>,
    ) -> ((VoxelData, Vec<String>), f64) {
        let mut warnings = Vec::new();
        let (data, origin) = to_voxels(samples, scaling, Path::new("t"), &mut warnings);
        ((data, warnings), origin)
    }

    #[test]
    fn gpu_types_are_kept_without_scaling() {
        assert_eq!(
            convert(Samples::U16(vec![0, 65535]), None).0,
            VoxelData::U16(vec![0, 65535])
        );
        assert_eq!(
            convert(Samples::I16(vec![-32768, 7]), None).0,
            VoxelData::I16(vec![-32768, 7])
        );
        assert_eq!(
            convert(Samples::I8(vec![-128, 127]), None).0,
            VoxelData::I16(vec![-128, 127])
        );
    }

    #[test]
    fn wide_integers_narrow_when_they_fit() {
        assert_eq!(
            convert(Samples::I32(vec![0, 65535]), None).0,
            VoxelData::U16(vec![0, 65535])
        );
        assert_eq!(
            convert(Samples::U32(vec![3, 7]), None).0,
            VoxelData::U16(vec![3, 7])
        );
        assert_eq!(
            convert(Samples::I32(vec![-5, 300]), None).0,
            VoxelData::I16(vec![-5, 300])
        );
        let (data, warnings) = convert(Samples::I32(vec![-5, 70000, (1 << 24) + 1]), None);
        assert_eq!(
            data,
            VoxelData::F32(vec![-5.0, 70000.0, (1u32 << 24) as f32])
        );
        assert_eq!(warnings.len(), 1, "{warnings:?}");
    }

    #[test]
    fn integral_scaling_keeps_integers() {
        // The CT case: u16 stored, inter -1024.
        assert_eq!(
            convert(Samples::U16(vec![0, 1024, 3000]), Some((1.0, -1024.0))).0,
            VoxelData::I16(vec![-1024, 0, 1976])
        );
        assert_eq!(
            convert(Samples::U8(vec![0, 100]), Some((2.0, 1.0))).0,
            VoxelData::U8(vec![1, 201])
        );
        assert_eq!(
            convert(Samples::U8(vec![0, 200]), Some((2.0, 0.0))).0,
            VoxelData::U16(vec![0, 400])
        );
        assert_eq!(
            convert(Samples::U16(vec![1, 2]), Some((0.5, 0.0))).0,
            VoxelData::F32(vec![0.5, 1.0])
        );
    }

    #[test]
    fn non_finite_values_become_the_low_end_with_a_warning() {
        let (data, warnings) = convert(
            Samples::F32(vec![f32::NAN, 2.0, f32::INFINITY, -1.0, f32::NEG_INFINITY]),
            None,
        );
        assert_eq!(data, VoxelData::F32(vec![-1.0, 2.0, -1.0, -1.0, -1.0]));
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("3 of 5 voxels"), "{}", warnings[0]);
        let (data, _) = convert(Samples::F64(vec![1e300, 4.0]), None);
        assert_eq!(data, VoxelData::F32(vec![4.0, 4.0]));
        let (data, _) = convert(Samples::F32(vec![f32::NAN; 3]), None);
        assert_eq!(data, VoxelData::F32(vec![0.0; 3]));
    }

    #[test]
    fn values_far_from_zero_are_stored_from_an_origin() {
        // f64 data 1e12 + [0, 1]: one f32 value without an origin.
        let values: Vec<f64> = (0..5).map(|i| 1e12 + f64::from(i) * 0.25).collect();
        let ((data, warnings), origin) = convert_with_origin(Samples::F64(values.clone()), None);
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(origin, 1e12 + 0.5);
        let stored: Vec<f64> = (0..5).map(|i| data.value(i) + origin).collect();
        assert_eq!(stored, values, "every value kept exactly");
        // Wide integers offset far from zero stay exact from an integral origin.
        let ints: Vec<i32> = (0..4).map(|i| 2_000_000_000 + i).collect();
        let ((data, warnings), origin) = convert_with_origin(Samples::I32(ints), None);
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(origin.fract(), 0.0);
        assert_eq!(data.value(3) + origin, 2_000_000_003.0);
        // A float scaling that moves small data far away (scl_inter 1e9).
        let ((data, _), origin) =
            convert_with_origin(Samples::U16(vec![0, 1, 2]), Some((0.5, 1e9)));
        assert_eq!(origin, 1e9 + 0.5);
        assert_eq!(data.value(0) + origin, 1e9);
        // Data near zero, or spread around it, keeps origin 0.
        assert_eq!(
            convert_with_origin(Samples::F64(vec![-3.0, 5.0]), None).1,
            0.0
        );
        assert_eq!(
            convert_with_origin(Samples::F64(vec![1000.0, 1010.0]), None).1,
            0.0
        );
    }

    #[test]
    fn streams_grow_only_with_their_data() {
        let bytes = [1u8, 0, 2, 0, 3];
        let r = read_samples(&bytes[..], SampleType::U16, false, 2, false).unwrap();
        assert_eq!(r, Samples::U16(vec![1, 2]));
        let r = read_samples(&bytes[..], SampleType::U16, true, 2, false).unwrap();
        assert_eq!(r, Samples::U16(vec![256, 512]));
        // A claim of 2^40 samples on five bytes: a short read, and no huge allocation.
        match read_samples(&bytes[..], SampleType::U16, false, 1 << 40, false) {
            Err(ReadError::Short { got: 5 }) => {}
            other => panic!("{other:?}"),
        }
    }
}

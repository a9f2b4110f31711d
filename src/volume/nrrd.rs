//! NRRD: `.nrrd` with attached data, and `.nhdr` (or `.nrrd`) with a detached `data file`.
//!
//! Supported: `raw` and `gzip` encodings; the types u8, i8, u16, i16, u32, i32, f32, f64 under
//! any of the spec's spellings; `sizes`; `spacings` or axis-aligned `space directions` (each
//! vector along one axis, in any order or sign; its length is the spacing); `endian`;
//! `line skip` and `byte skip` (-1 for raw: the data ends the file). Axes past the third are
//! volumes, of which the first is used (a warning says so); a non-spatial axis among the first
//! three (a `kinds` entry such as `vector` or `RGB-color`, or a `none` space direction) is an
//! error. Orientation is not applied: the volume is shown in index space, as docs/MODEL.md §1 defines.
//! docs/FORMATS.md has the rest.

use std::io::{BufRead, Read, Seek};
use std::path::{Path, PathBuf};

use flate2::read::MultiGzDecoder;

use super::samples::{
    drain_gzip_tail, gzip_bound, io_error, open_regular_file, read_samples, seek_to, skip,
    skip_lines, to_voxels, voxel_bytes, ReadError, SampleType, Samples,
};
use super::{Loaded, Volume};
use crate::error::{Error, Result};

/// The longest header read (a real one is a few hundred bytes).
pub const MAX_HEADER_BYTES: u64 = 1 << 20;

/// The data encodings read.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    Raw,
    Gzip,
}

/// The fields of a NRRD header that reading uses, as the header gives them.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    /// The `N` of the `NRRD000N` magic.
    pub version: u8,
    pub sample: SampleType,
    pub dimension: usize,
    pub sizes: Vec<u64>,
    /// `spacings`, one per axis (NaN for none).
    pub spacings: Option<Vec<f64>>,
    /// `space dimension`, or that of `space`.
    pub space_dimension: Option<usize>,
    /// `space directions`, one per axis: a vector, or `None` for a `none` entry.
    pub space_directions: Option<Vec<Option<Vec<f64>>>>,
    pub kinds: Option<Vec<String>>,
    /// `endian`: `Some(true)` for big.
    pub big_endian: Option<bool>,
    pub encoding: Encoding,
    /// `data file`, where the data is detached.
    pub data_file: Option<String>,
    pub line_skip: u64,
    /// `byte skip`; -1 means the data ends the file (raw only).
    pub byte_skip: i64,
    /// Lines that were not understood (fields unknown to the spec), as warnings.
    pub warnings: Vec<String>,
}

/// The sample type of a NRRD `type` name, or a message naming the unsupported one.
pub fn sample_type(name: &str) -> std::result::Result<SampleType, String> {
    let name = name.split_whitespace().collect::<Vec<_>>().join(" ");
    Ok(match name.as_str() {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => SampleType::U8,
        "signed char" | "int8" | "int8_t" => SampleType::I8,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            SampleType::U16
        }
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            SampleType::I16
        }
        "uint" | "unsigned int" | "uint32" | "uint32_t" => SampleType::U32,
        "int" | "signed int" | "int32" | "int32_t" => SampleType::I32,
        "float" => SampleType::F32,
        "double" => SampleType::F64,
        "longlong" | "long long" | "long long int" | "signed long long"
        | "signed long long int" | "int64" | "int64_t" | "ulonglong" | "unsigned long long"
        | "unsigned long long int" | "uint64" | "uint64_t" | "block" => {
            return Err(format!(
                "type {name:?} is not supported; supported are 8-, 16- and 32-bit integers, float and double"
            ))
        }
        _ => return Err(format!("type {name:?} is not a NRRD type")),
    })
}

/// Parses the header's lines (the magic first; up to, not including, the blank line that ends
/// it). The message says what is wrong.
pub fn parse_header<S: AsRef<str>>(lines: &[S]) -> std::result::Result<Header, String> {
    let version = parse_magic(lines.first().map_or("", |l| l.as_ref()))?;
    let (fields, unknown) = collect_fields(lines.get(1..).unwrap_or(&[]))?;
    let get = |name: &str| fields.get(name).map(String::as_str);
    let required =
        |name: &str| get(name).ok_or_else(|| format!("the header has no {name:?} field"));

    let sample = sample_type(required("type")?)?;
    let dimension: usize = parse_number(required("dimension")?, "dimension")?;
    if !(1..=16).contains(&dimension) {
        return Err(format!("dimension {dimension} must be 1 to 16"));
    }
    let sizes: Vec<u64> = per_axis(required("sizes")?, "sizes", dimension, |s| {
        match s.parse::<i64>() {
            Ok(v) if v > 0 => Ok(v as u64),
            Ok(v) => Err(format!("size {v} must be positive")),
            Err(_) => Err(format!("size {:?} is not a whole number", truncate(s))),
        }
    })?;
    let spacings = get("spacings")
        .map(|v| {
            per_axis(v, "spacings", dimension, |s| {
                parse_float(s).ok_or_else(|| format!("spacing {:?} is not a number", truncate(s)))
            })
        })
        .transpose()?;
    let space_dimension = parse_space_dimension(get("space dimension"), get("space"))?;
    let space_directions = get("space directions")
        .map(|v| parse_directions(v, dimension, space_dimension))
        .transpose()?;
    let kinds = get("kinds")
        .map(|v| per_axis(v, "kinds", dimension, |s| Ok(s.to_string())))
        .transpose()?;
    let big_endian = get("endian").map(parse_endian).transpose()?;
    let encoding = parse_encoding(required("encoding")?)?;
    let data_file = get("data file").map(str::to_string);
    let line_skip = get("line skip")
        .map(|v| parse_number::<u64>(v, "line skip"))
        .transpose()?
        .unwrap_or(0);
    let byte_skip = get("byte skip")
        .map(|v| parse_number::<i64>(v, "byte skip"))
        .transpose()?
        .unwrap_or(0);
    if byte_skip < -1 {
        return Err(format!("byte skip {byte_skip} must be -1 or more"));
    }
    Ok(Header {
        version,
        sample,
        dimension,
        sizes,
        spacings,
        space_dimension,
        space_directions,
        kinds,
        big_endian,
        encoding,
        data_file,
        line_skip,
        byte_skip,
        warnings: unknown_fields_warning(&unknown).into_iter().collect(),
    })
}

/// The `N` of the `NRRD000N` magic line.
fn parse_magic(line: &str) -> std::result::Result<u8, String> {
    let magic = line.trim_end();
    match magic.strip_prefix("NRRD000") {
        // NRRD0001 to NRRD0005 are the versions teem defines; a later one may mean what this
        // reader does not know.
        Some(v) if v.len() == 1 && (b'1'..=b'5').contains(&v.as_bytes()[0]) => {
            Ok(v.as_bytes()[0] - b'0')
        }
        _ => Err(format!(
            "not a NRRD file: the first line is {:?}, expected \"NRRD0001\" to \"NRRD0005\"",
            truncate(magic)
        )),
    }
}

/// The header's fields by canonical name (a map, so that a megabyte of short lines stays
/// linear), and the names of those this reader does not know.
fn collect_fields<S: AsRef<str>>(
    lines: &[S],
) -> std::result::Result<(std::collections::HashMap<String, String>, Vec<String>), String> {
    let mut fields: std::collections::HashMap<String, String> = Default::default();
    let mut unknown: Vec<String> = Vec::new();
    for (index, line) in lines.iter().enumerate() {
        let line = line.as_ref().trim_end_matches(['\r', '\n']);
        if line.starts_with('#') {
            continue;
        }
        let field = line.find(": ");
        let key_value = line.find(":=");
        match (field, key_value) {
            (Some(f), kv) if kv.map_or(true, |kv| f < kv) => {
                let name = line[..f].trim().to_ascii_lowercase();
                let value = line[f + 2..].trim().to_string();
                let key = canonical(&name);
                if !KNOWN_FIELDS.contains(&key.as_str()) {
                    unknown.push(truncate(&name));
                }
                if fields.insert(key, value).is_some() {
                    return Err(format!("field {:?} is given twice", truncate(&name)));
                }
            }
            (_, Some(_)) => {} // key:=value pairs carry no geometry
            _ => {
                // The magic is line 1.
                return Err(format!(
                    "header line {} is {:?}: neither \"field: value\" nor \"key:=value\"",
                    index + 2,
                    truncate(line)
                ));
            }
        }
    }
    Ok((fields, unknown))
}

/// `space dimension` and the dimension `space` implies, which must agree.
fn parse_space_dimension(
    given: Option<&str>,
    space: Option<&str>,
) -> std::result::Result<Option<usize>, String> {
    let given = given
        .map(|v| parse_number::<usize>(v, "space dimension"))
        .transpose()?;
    let Some(space) = space else {
        return Ok(given);
    };
    let d = space_dimension_of(space)?;
    match given {
        Some(s) if s != d => Err(format!(
            "space {space:?} is {d}-D but space dimension says {s}"
        )),
        _ => Ok(Some(d)),
    }
}

/// `endian`: whether the data is big-endian.
fn parse_endian(value: &str) -> std::result::Result<bool, String> {
    match value {
        "little" => Ok(false),
        "big" => Ok(true),
        other => Err(format!(
            "endian {:?} is not \"little\" or \"big\"",
            truncate(other)
        )),
    }
}

/// `encoding`: raw or gzip; the others NRRD defines are refused by name.
fn parse_encoding(value: &str) -> std::result::Result<Encoding, String> {
    match value {
        "raw" => Ok(Encoding::Raw),
        "gzip" | "gz" => Ok(Encoding::Gzip),
        e @ ("ascii" | "text" | "txt" | "hex" | "bzip2" | "bz2" | "zrl") => {
            Err(format!("encoding {e:?} is not supported; use raw or gzip"))
        }
        other => Err(format!(
            "encoding {:?} is not a NRRD encoding",
            truncate(other)
        )),
    }
}

/// One warning naming the first five unknown fields, where there are any.
fn unknown_fields_warning(unknown: &[String]) -> Option<String> {
    if unknown.is_empty() {
        return None;
    }
    let shown: Vec<String> = unknown.iter().take(5).map(|n| format!("{n:?}")).collect();
    let more = if unknown.len() > 5 {
        format!(" and {} more", unknown.len() - 5)
    } else {
        String::new()
    };
    Some(format!(
        "unknown field{} {}{more} ignored",
        if unknown.len() == 1 { "" } else { "s" },
        shown.join(", ")
    ))
}

/// Fields of the NRRD spec (canonical spellings); those not used above are ignored.
const KNOWN_FIELDS: [&str; 30] = [
    "type",
    "dimension",
    "sizes",
    "spacings",
    "space dimension",
    "space",
    "space directions",
    "kinds",
    "endian",
    "encoding",
    "data file",
    "line skip",
    "byte skip",
    "content",
    "block size",
    "min",
    "max",
    "old min",
    "old max",
    "number",
    "thicknesses",
    "axis mins",
    "axis maxs",
    "centers",
    "labels",
    "units",
    "space units",
    "space origin",
    "measurement frame",
    "sample units",
];

/// A field name in its canonical spelling (the spec allows `datafile` for `data file`, ...).
fn canonical(name: &str) -> String {
    match name {
        "datafile" => "data file",
        "lineskip" => "line skip",
        "byteskip" => "byte skip",
        "blocksize" => "block size",
        "oldmin" => "old min",
        "oldmax" => "old max",
        "axismins" => "axis mins",
        "axismaxs" => "axis maxs",
        "centerings" => "centers",
        "sampleunits" => "sample units",
        other => other,
    }
    .to_string()
}

/// At most 60 characters of untrusted text, for messages.
fn truncate(s: &str) -> String {
    s.chars().take(60).collect()
}

fn parse_number<T: std::str::FromStr>(s: &str, what: &str) -> std::result::Result<T, String> {
    s.trim()
        .parse()
        .map_err(|_| format!("{what} {:?} is not a valid whole number", truncate(s)))
}

fn parse_float(s: &str) -> Option<f64> {
    match s.to_ascii_lowercase().as_str() {
        "nan" => Some(f64::NAN),
        _ => s.parse().ok(),
    }
}

fn per_axis<T>(
    value: &str,
    what: &str,
    dimension: usize,
    parse: impl Fn(&str) -> std::result::Result<T, String>,
) -> std::result::Result<Vec<T>, String> {
    let items: Vec<&str> = value.split_whitespace().collect();
    if items.len() != dimension {
        return Err(format!(
            "{what} has {} entries, dimension is {dimension}",
            items.len()
        ));
    }
    items.into_iter().map(parse).collect()
}

fn space_dimension_of(space: &str) -> std::result::Result<usize, String> {
    Ok(match space.to_ascii_lowercase().as_str() {
        "right-anterior-superior"
        | "ras"
        | "left-anterior-superior"
        | "las"
        | "left-posterior-superior"
        | "lps"
        | "scanner-xyz"
        | "3d-right-handed"
        | "3d-left-handed" => 3,
        "right-anterior-superior-time"
        | "ras-time"
        | "left-anterior-superior-time"
        | "las-time"
        | "left-posterior-superior-time"
        | "lps-time"
        | "scanner-xyz-time"
        | "3d-right-handed-time"
        | "3d-left-handed-time" => 4,
        _ => return Err(format!("space {:?} is not a NRRD space", truncate(space))),
    })
}

fn parse_directions(
    value: &str,
    dimension: usize,
    space_dimension: Option<usize>,
) -> std::result::Result<Vec<Option<Vec<f64>>>, String> {
    let mut out = Vec::new();
    let mut rest = value.trim();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("none") {
            out.push(None);
            rest = r.trim_start();
        } else if let Some(r) = rest.strip_prefix('(') {
            let end = r
                .find(')')
                .ok_or_else(|| "space directions: a vector has no closing \")\"".to_string())?;
            let vector = r[..end]
                .split(',')
                .map(|c| {
                    c.trim().parse::<f64>().map_err(|_| {
                        format!("space directions: {:?} is not a number", truncate(c.trim()))
                    })
                })
                .collect::<std::result::Result<Vec<f64>, String>>()?;
            out.push(Some(vector));
            rest = r[end + 1..].trim_start();
        } else {
            return Err(format!(
                "space directions: {:?} is neither a vector \"(x,y,z)\" nor \"none\"",
                truncate(rest)
            ));
        }
        if out.len() > dimension {
            break;
        }
    }
    if out.len() != dimension {
        return Err(format!(
            "space directions has {} entries, dimension is {dimension}",
            out.len()
        ));
    }
    let len = out.iter().flatten().map(Vec::len).next();
    if let Some(len) = len {
        if out.iter().flatten().any(|v| v.len() != len) {
            return Err("space directions: the vectors have different lengths".into());
        }
        if let Some(d) = space_dimension {
            if d != len {
                return Err(format!(
                    "space directions: vectors of {len} components in a {d}-D space"
                ));
            }
        }
    }
    Ok(out)
}

/// Kinds that are not spatial (a per-voxel vector or list).
fn is_non_spatial_kind(kind: &str) -> bool {
    !matches!(
        kind.to_ascii_lowercase().as_str(),
        "domain" | "space" | "time" | "???" | "none"
    )
}

/// What the header says to read.
struct Plan {
    dims: [u32; 3],
    spacing: [f64; 3],
    count: usize,
    first_bytes: u64,
    total_bytes: u64,
    big_endian: bool,
}

impl Plan {
    fn of(h: &Header, path: &Path, warnings: &mut Vec<String>) -> Result<Plan> {
        let fail = |m: String| Error::file(path, m);
        let spatial = h.dimension.min(3);
        if let Some(kinds) = &h.kinds {
            if let Some((axis, kind)) = kinds
                .iter()
                .enumerate()
                .take(spatial)
                .find(|(_, k)| is_non_spatial_kind(k))
            {
                return Err(fail(format!(
                    "axis {axis} is of kind {:?}, not spatial; only scalar volumes are supported",
                    truncate(kind)
                )));
            }
        }
        let mut spacing = [1.0f64; 3];
        if let Some(directions) = &h.space_directions {
            if h.spacings.is_some() {
                warnings.push(format!(
                    "{}: both spacings and space directions are given; the space directions are used",
                    path.display()
                ));
            }
            for axis in 0..spatial {
                let v = directions[axis].as_ref().ok_or_else(|| {
                    fail(format!(
                        "axis {axis} has space direction none; only scalar volumes are supported"
                    ))
                })?;
                spacing[axis] = axis_aligned_length(v)
                    .map_err(|m| fail(format!("space direction of axis {axis} {v:?}: {m}")))?;
            }
        } else if let Some(spacings) = &h.spacings {
            for axis in 0..spatial {
                let s = spacings[axis];
                if s.is_nan() {
                    continue; // none given: 1
                }
                if !s.is_finite() || s == 0.0 {
                    return Err(fail(format!(
                        "spacing {s} of axis {axis} must be non-zero and finite"
                    )));
                }
                spacing[axis] = s.abs();
            }
        }
        let mut sizes = [1u64; 3];
        sizes[..spatial].copy_from_slice(&h.sizes[..spatial]);
        if sizes.iter().any(|&s| s > u64::from(u32::MAX)) {
            return Err(fail(format!("sizes {:?} must be 32-bit", h.sizes)));
        }
        let (count, first_bytes) = voxel_bytes(&sizes, h.sample)
            .ok_or_else(|| fail(format!("sizes {:?} overflow", h.sizes)))?;
        let (_, total_bytes) = voxel_bytes(&h.sizes, h.sample)
            .ok_or_else(|| fail(format!("sizes {:?} overflow", h.sizes)))?;
        let volumes: u64 = h.sizes[spatial..].iter().product();
        if volumes > 1 {
            warnings.push(format!(
                "{}: a {}-D file of {volumes} volumes; using the first",
                path.display(),
                h.dimension
            ));
        }
        let big_endian = match h.big_endian {
            Some(big) => big,
            None => {
                if h.sample.size() > 1 {
                    warnings.push(format!(
                        "{}: no endian field for {}-byte samples; assuming little",
                        path.display(),
                        h.sample.size()
                    ));
                }
                false
            }
        };
        Ok(Plan {
            dims: [sizes[0] as u32, sizes[1] as u32, sizes[2] as u32],
            spacing,
            count,
            first_bytes,
            total_bytes,
            big_endian,
        })
    }
}

/// The length of an axis-aligned vector: exactly one component is non-zero (relative to the
/// largest, below 1e-6 counts as zero).
fn axis_aligned_length(v: &[f64]) -> std::result::Result<f64, String> {
    if v.iter().any(|c| !c.is_finite()) {
        return Err("not finite".into());
    }
    let largest = v.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if largest == 0.0 {
        return Err("zero".into());
    }
    let along = v.iter().filter(|c| c.abs() > largest * 1e-6).count();
    if along != 1 {
        return Err("not axis-aligned (oblique directions are not supported)".into());
    }
    Ok(largest)
}

/// Reads a `.nrrd` or `.nhdr` file (and its detached data file).
pub fn read(path: &Path) -> Result<Loaded> {
    let (file, len) = open_regular_file(path)?;
    let detached_base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    read_from(
        std::io::BufReader::new(file),
        len,
        path,
        Some(&detached_base),
    )
}

/// The header of a `.nrrd` or `.nhdr` file, checked as reading checks it, and the detached
/// data file it names (which must be a regular file), without reading the data.
pub fn probe(path: &Path) -> Result<super::Probe> {
    let (file, _) = open_regular_file(path)?;
    let (lines, _) = read_header_lines(&mut std::io::BufReader::new(file), path)?;
    let header = parse_header(&lines).map_err(|m| Error::file(path, m))?;
    let plan = Plan::of(&header, path, &mut Vec::new())?;
    let mut files = vec![path.to_path_buf()];
    if let Some(name) = header.data_file.as_deref() {
        let data_path = detached_path(path, name)?;
        open_regular_file(&data_path)?;
        files.push(data_path);
    }
    Ok(super::Probe {
        dims: plan.dims,
        stored: header.sample,
        scaling: None,
        files,
    })
}

/// The path of the detached data file `name` a header at `path` gives; lists and patterns of
/// several files are refused.
fn detached_path(path: &Path, name: &str) -> Result<PathBuf> {
    if name == "LIST" || name.contains('%') {
        return Err(Error::file(
            path,
            format!(
                "data file {:?}: data split over several files is not supported",
                truncate(name)
            ),
        ));
    }
    Ok(path.parent().unwrap_or(Path::new("")).join(name))
}

/// Reads a NRRD file with attached data from memory; `name` is the file name errors and
/// warnings carry. A detached `data file` is refused. The parser behind [`read`], for tests
/// and fuzzing.
pub fn from_bytes(bytes: &[u8], name: &Path) -> Result<Loaded> {
    read_from(std::io::Cursor::new(bytes), bytes.len() as u64, name, None)
}

/// Reads the header's lines, up to the blank line that ends it or the end of the stream.
fn read_header_lines<R: BufRead>(reader: &mut R, path: &Path) -> Result<(Vec<String>, bool)> {
    let mut lines = Vec::new();
    let mut used = 0u64;
    let mut line = Vec::new();
    loop {
        line.clear();
        let n = (&mut *reader)
            .take(MAX_HEADER_BYTES - used)
            .read_until(b'\n', &mut line)
            .map_err(|e| io_error(path, &e, false))?;
        used += n as u64;
        if n == 0 {
            return Ok((lines, false));
        }
        if lines.is_empty() && !line.starts_with(b"NRRD") {
            let first = String::from_utf8_lossy(&line[..line.len().min(16)]).into_owned();
            return Err(Error::file(
                path,
                format!(
                    "not a NRRD file: it starts with {:?}, expected \"NRRD000N\"",
                    first.trim_end()
                ),
            ));
        }
        if line.last() != Some(&b'\n') {
            if used >= MAX_HEADER_BYTES {
                return Err(Error::file(
                    path,
                    format!("the header is longer than {MAX_HEADER_BYTES} bytes (no blank line ends it)"),
                ));
            }
            // The last line of a detached header may lack its newline.
            lines.push(String::from_utf8_lossy(&line).into_owned());
            return Ok((lines, false));
        }
        let text = String::from_utf8_lossy(&line);
        let text = text.trim_end_matches(['\n', '\r']);
        if text.is_empty() {
            return Ok((lines, true));
        }
        lines.push(text.to_string());
    }
}

fn read_from<R: BufRead + Seek>(
    mut reader: R,
    len: u64,
    path: &Path,
    detached_base: Option<&Path>,
) -> Result<Loaded> {
    let (lines, blank) = read_header_lines(&mut reader, path)?;
    let header = parse_header(&lines).map_err(|m| Error::file(path, m))?;
    let mut warnings: Vec<String> = header
        .warnings
        .iter()
        .map(|w| format!("{}: {w}", path.display()))
        .collect();
    let plan = Plan::of(&header, path, &mut warnings)?;
    let samples = match header.data_file.as_deref() {
        None => {
            if !blank {
                return Err(Error::file(
                    path,
                    "the header has neither a data file field nor a blank line before attached data",
                ));
            }
            read_data(reader, len, path, &header, &plan)?
        }
        Some(name) => {
            detached_path(path, name)?;
            let Some(base) = detached_base else {
                return Err(Error::file(
                    path,
                    format!(
                        "data file {:?}: detached data cannot be read from memory",
                        truncate(name)
                    ),
                ));
            };
            let data_path: PathBuf = base.join(name);
            let (file, data_len) = open_regular_file(&data_path)?;
            read_data(
                std::io::BufReader::new(file),
                data_len,
                &data_path,
                &header,
                &plan,
            )?
        }
    };
    let (data, origin) = to_voxels(samples, None, path, &mut warnings);
    let volume = Volume::with_origin(plan.dims, plan.spacing, data, origin)
        .map_err(|e| Error::file(path, e))?;
    Ok(Loaded {
        volume,
        warnings,
        format: "NRRD",
        file_type: header.sample,
        scaling: None,
    })
}

/// Reads the samples from `reader`, positioned where the data (or its line skip) starts in a
/// file of `len` bytes named `path`.
fn read_data<R: BufRead + Seek>(
    mut reader: R,
    len: u64,
    path: &Path,
    header: &Header,
    plan: &Plan,
) -> Result<Samples> {
    let gzip = header.encoding == Encoding::Gzip;
    let io = |e: std::io::Error| io_error(path, &e, false);
    if !skip_lines(&mut reader, header.line_skip).map_err(io)? {
        return Err(Error::file(
            path,
            format!(
                "data is shorter than the header says: the file ends within its line skip of {}",
                header.line_skip
            ),
        ));
    }
    let start = reader.stream_position().map_err(io)?;
    let available = len.saturating_sub(start);
    if !gzip {
        let offset = if header.byte_skip == -1 {
            if plan.total_bytes > available {
                return Err(Error::file(
                    path,
                    format!(
                        "data is shorter than the header says: {available} bytes of data, sizes {:?} of {} need {}",
                        header.sizes, header.sample, plan.total_bytes
                    ),
                ));
            }
            len - plan.total_bytes
        } else {
            let skip = header.byte_skip as u64;
            let needed = skip.saturating_add(plan.total_bytes);
            if needed > available {
                let after = if skip > 0 {
                    format!(" after a byte skip of {skip}")
                } else {
                    String::new()
                };
                return Err(Error::file(
                    path,
                    format!(
                        "data is shorter than the header says: {available} bytes of data, sizes {:?} of {}{after} need {needed}",
                        header.sizes, header.sample
                    ),
                ));
            }
            start + skip
        };
        seek_to(&mut reader, offset).map_err(io)?;
        return read_samples(reader, header.sample, plan.big_endian, plan.count, true)
            .map_err(|e| e.into_error(path, plan.first_bytes, false));
    }
    if header.byte_skip == -1 {
        return Err(Error::file(
            path,
            "byte skip -1 is only meaningful for raw encoding",
        ));
    }
    let skip_bytes = header.byte_skip as u64;
    let needed = skip_bytes.saturating_add(plan.first_bytes);
    let bound = gzip_bound(available);
    if needed > bound {
        return Err(Error::file(
            path,
            format!(
                "the header claims {needed} bytes (sizes {:?} of {}), more than {available} bytes of gzip data can hold ({bound} at most)",
                header.sizes, header.sample
            ),
        ));
    }
    let mut stream = MultiGzDecoder::new(reader);
    let skipped = skip(&mut stream, skip_bytes).map_err(|e| io_error(path, &e, true))?;
    if skipped < skip_bytes {
        return Err(ReadError::Short { got: skipped }.into_error(path, needed, true));
    }
    let samples = read_samples(
        &mut stream,
        header.sample,
        plan.big_endian,
        plan.count,
        false,
    )
    .map_err(|e| match e {
        ReadError::Short { got } => ReadError::Short {
            got: got + skip_bytes,
        },
        other => other,
    })
    .map_err(|e| e.into_error(path, needed, true))?;
    drain_gzip_tail(&mut stream).map_err(|e| io_error(path, &e, true))?;
    Ok(samples)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header(extra: &[&str]) -> std::result::Result<Header, String> {
        let mut lines = vec!["NRRD0004"];
        lines.extend_from_slice(extra);
        parse_header(&lines)
    }

    const BASE: [&str; 5] = [
        "type: unsigned short",
        "dimension: 3",
        "sizes: 4 3 2",
        "endian: big",
        "encoding: raw",
    ];

    #[test]
    fn fields_are_read() {
        let mut lines = BASE.to_vec();
        lines.extend([
            "# a comment",
            "space: left-posterior-superior",
            "space directions: (0,0,2.5) (-1.5,0,0) (0,0.75,0)",
            "kinds: domain domain domain",
            "data file: x.raw.gz",
            "line skip: 2",
            "byteskip: 7",
            "DICOM_tag:=value: with colon",
        ]);
        let h = header(&lines).expect("parse");
        assert_eq!(h.version, 4);
        assert_eq!(h.sample, SampleType::U16);
        assert_eq!(h.dimension, 3);
        assert_eq!(h.sizes, vec![4, 3, 2]);
        assert_eq!(h.space_dimension, Some(3));
        assert_eq!(
            h.space_directions,
            Some(vec![
                Some(vec![0.0, 0.0, 2.5]),
                Some(vec![-1.5, 0.0, 0.0]),
                Some(vec![0.0, 0.75, 0.0])
            ])
        );
        assert_eq!(h.big_endian, Some(true));
        assert_eq!(h.encoding, Encoding::Raw);
        assert_eq!(h.data_file.as_deref(), Some("x.raw.gz"));
        assert_eq!((h.line_skip, h.byte_skip), (2, 7));
        assert!(h.warnings.is_empty(), "{:?}", h.warnings);
        let mut w = Vec::new();
        let plan = Plan::of(&h, Path::new("t.nhdr"), &mut w).expect("plan");
        assert_eq!(plan.spacing, [2.5, 1.5, 0.75]);
    }

    #[test]
    fn type_spellings() {
        for (names, t) in [
            (
                &["uchar", "unsigned char", "uint8", "uint8_t"][..],
                SampleType::U8,
            ),
            (&["signed char", "int8", "int8_t"][..], SampleType::I8),
            (
                &["short", "short int", "signed  short", "int16_t"][..],
                SampleType::I16,
            ),
            (
                &["ushort", "unsigned short int", "uint16"][..],
                SampleType::U16,
            ),
            (&["int", "signed int", "int32"][..], SampleType::I32),
            (&["uint", "unsigned int", "uint32_t"][..], SampleType::U32),
            (&["float"][..], SampleType::F32),
            (&["double"][..], SampleType::F64),
        ] {
            for name in names {
                assert_eq!(sample_type(name), Ok(t), "{name}");
            }
        }
        assert!(sample_type("int64").unwrap_err().contains("not supported"));
        assert!(sample_type("complex")
            .unwrap_err()
            .contains("not a NRRD type"));
    }

    #[test]
    fn header_errors() {
        let with = |replace: &str, by: &str| {
            let lines: Vec<&str> = BASE
                .iter()
                .map(|l| if l.starts_with(replace) { by } else { l })
                .collect();
            header(&lines).unwrap_err()
        };
        assert!(with("sizes", "sizes: 4 3").contains("2 entries"));
        assert!(with("sizes", "sizes: 4 0 2").contains("positive"));
        assert!(with("sizes", "sizes: 4 -3 2").contains("positive"));
        assert!(with("encoding", "encoding: bzip2").contains("not supported"));
        assert!(with("endian", "endian: middle").contains("endian"));
        assert!(with("dimension", "dimension: 0").contains("dimension"));
        assert!(parse_header(&["NRRD", "type: float"])
            .unwrap_err()
            .contains("not a NRRD"));
        assert!(header(&["type: float"])
            .unwrap_err()
            .contains("no \"dimension\""));
        let mut lines = BASE.to_vec();
        lines.push("space directions: (1,1,0) (0,1,0) (0,0,1)");
        let h = header(&lines).expect("parse");
        let err = Plan::of(&h, Path::new("t"), &mut Vec::new()).err().unwrap();
        assert!(err.to_string().contains("not axis-aligned"), "{err}");
    }
}

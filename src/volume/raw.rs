//! `NAME.raw` voxels with a `NAME.json` sidecar (docs/MODEL.md §1):
//! `{"dims": [nx, ny, nz], "spacing": [sx, sy, sz], "dtype": "u8"|"u16"|"i16"|"f32", "endian": "little"|"big"}`.
//! The file's size is checked against the sidecar before anything is allocated. The sample
//! decoding every reader shares is in [`super::samples`].

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::Deserialize;

pub use super::samples::SampleType;
use super::samples::{one_line, open_regular_file, read_samples, to_voxels, voxel_bytes};
use super::{Loaded, Volume};
use crate::error::{Error, Result};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Sidecar {
    dims: [u64; 3],
    spacing: Option<[f64; 3]>,
    dtype: String,
    endian: Option<String>,
}

/// The sidecar beside `raw`: same stem, `.json`.
pub fn sidecar_path(raw: &Path) -> PathBuf {
    raw.with_extension("json")
}

/// Reads `raw` and its sidecar.
pub fn load(raw: &Path) -> Result<Volume> {
    read(raw).map(|loaded| loaded.volume)
}

/// The sidecar's layout and the data file's size, checked, without reading the data.
pub fn probe(raw: &Path) -> Result<super::Probe> {
    let (_, actual) = open_regular_file(raw)?;
    let json_path = sidecar_path(raw);
    let layout = parse_sidecar(&read_sidecar(&json_path)?, &json_path)?;
    check_raw_size(actual, &layout, raw)?;
    Ok(super::Probe {
        dims: layout.dims,
        stored: layout.sample,
        scaling: None,
        files: vec![raw.to_path_buf(), json_path],
    })
}

/// Reads `raw` and its sidecar, with the warnings the reading produced.
pub fn read(raw: &Path) -> Result<Loaded> {
    let (file, actual) = open_regular_file(raw)?;
    let json_path = sidecar_path(raw);
    let text = read_sidecar(&json_path)?;
    let layout = parse_sidecar(&text, &json_path)?;
    check_raw_size(actual, &layout, raw)?;
    finish(std::io::BufReader::new(file), layout, raw, &json_path)
}

/// Reads a raw volume from memory: `sidecar` is the JSON text, `data` the voxels. `name` is
/// the file name errors and warnings carry. The parser behind [`read`], for tests and fuzzing.
pub fn from_parts(sidecar: &[u8], data: &[u8], name: &Path) -> Result<Loaded> {
    let text = std::str::from_utf8(sidecar)
        .map_err(|e| Error::file(name, format!("malformed sidecar: not UTF-8 ({e})")))?;
    let layout = parse_sidecar(text, name)?;
    check_raw_size(data.len() as u64, &layout, name)?;
    finish(std::io::Cursor::new(data), layout, name, name)
}

struct RawLayout {
    dims: [u32; 3],
    spacing: [f64; 3],
    sample: SampleType,
    big_endian: bool,
    count: usize,
    bytes: u64,
}

fn read_sidecar(json_path: &Path) -> Result<String> {
    let (file, len) = open_regular_file(json_path)
        .map_err(|e| Error::file(json_path, format!("the raw sidecar: {}", message_of(&e))))?;
    // A sidecar is a line of JSON; a megabyte is far beyond any real one.
    if len > 1 << 20 {
        return Err(Error::file(
            json_path,
            format!("malformed sidecar: {len} bytes is too large for a JSON sidecar"),
        ));
    }
    let mut bytes = Vec::new();
    std::io::Read::read_to_end(&mut std::io::Read::take(file, 1 << 20), &mut bytes)
        .map_err(|e| Error::file(json_path, format!("cannot read the raw sidecar: {e}")))?;
    String::from_utf8(bytes)
        .map_err(|e| Error::file(json_path, format!("malformed sidecar: not UTF-8 ({e})")))
}

fn message_of(error: &Error) -> String {
    match error {
        Error::File { message, .. } => message.clone(),
        other => other.to_string(),
    }
}

fn parse_sidecar(text: &str, json_path: &Path) -> Result<RawLayout> {
    // serde_json quotes keys as they are: escape them, or a key with a newline breaks the
    // one-line error (found by the raw fuzz target).
    let sidecar: Sidecar = serde_json::from_str(text).map_err(|e| {
        Error::file(
            json_path,
            format!("malformed sidecar: {}", one_line(&e.to_string())),
        )
    })?;
    let sample = match SampleType::from_name(&sidecar.dtype) {
        Some(t) => t,
        None => {
            return Err(Error::file(
                json_path,
                format!(
                    "dtype {:?} is not one of u8, u16, i16, f32 (or i8, u32, i32, f64)",
                    sidecar.dtype
                ),
            ))
        }
    };
    let big_endian = match sidecar.endian.as_deref() {
        None | Some("little") => false,
        Some("big") => true,
        Some(other) => {
            return Err(Error::file(
                json_path,
                format!("endian {other:?} is not \"little\" or \"big\""),
            ))
        }
    };
    if sidecar
        .dims
        .iter()
        .any(|&d| d == 0 || d > u64::from(u32::MAX))
    {
        return Err(Error::file(
            json_path,
            format!("dims {:?} must be positive 32-bit sizes", sidecar.dims),
        ));
    }
    let spacing = sidecar.spacing.unwrap_or([1.0; 3]);
    if spacing.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(Error::file(
            json_path,
            format!("spacing {spacing:?} must be positive and finite"),
        ));
    }
    let (count, bytes) = voxel_bytes(&sidecar.dims, sample)
        .ok_or_else(|| Error::file(json_path, format!("dims {:?} overflow", sidecar.dims)))?;
    let [nx, ny, nz] = sidecar.dims;
    Ok(RawLayout {
        dims: [nx as u32, ny as u32, nz as u32],
        spacing,
        sample,
        big_endian,
        count,
        bytes,
    })
}

fn check_raw_size(actual: u64, layout: &RawLayout, raw: &Path) -> Result<()> {
    if actual != layout.bytes {
        let what = if actual < layout.bytes {
            "data is shorter than the sidecar says"
        } else {
            "data is longer than the sidecar says"
        };
        return Err(Error::file(
            raw,
            format!(
                "{what}: the file holds {actual} bytes, dims {:?} of {} need {}",
                layout.dims, layout.sample, layout.bytes
            ),
        ));
    }
    Ok(())
}

fn finish<R: Read>(reader: R, layout: RawLayout, raw: &Path, json_path: &Path) -> Result<Loaded> {
    let samples = read_samples(reader, layout.sample, layout.big_endian, layout.count, true)
        .map_err(|e| e.into_error(raw, layout.bytes, false))?;
    let mut warnings = Vec::new();
    let (data, origin) = to_voxels(samples, None, raw, &mut warnings);
    let volume = Volume::with_origin(layout.dims, layout.spacing, data, origin)
        .map_err(|e| Error::file(json_path, e))?;
    Ok(Loaded {
        volume,
        warnings,
        format: "raw",
        file_type: layout.sample,
        scaling: None,
    })
}

/// Writes `volume` as `raw` plus its sidecar (little-endian), both whole or not at all and
/// never through a link. Voxels stored relative to an origin are written as their f64 raw
/// values.
pub fn save(volume: &Volume, raw: &Path) -> Result<()> {
    use crate::output::file::{FileFormat, Outputs};
    let [sx, sy, sz] = volume.spacing();
    let (dtype, bytes) = if volume.origin() == 0.0 {
        (volume.data().type_name(), volume.data().as_bytes().to_vec())
    } else {
        let values = (0..volume.data().len()).flat_map(|i| volume.raw_value(i).to_le_bytes());
        ("f64", values.collect())
    };
    let sidecar = format!(
        "{{\"dims\": {:?}, \"spacing\": [{sx}, {sy}, {sz}], \"dtype\": \"{dtype}\", \"endian\": \"little\"}}\n",
        volume.dims(),
    );
    let json_path = sidecar_path(raw);
    Outputs::prepare(
        &[
            (raw, FileFormat::Raw),
            (json_path.as_path(), FileFormat::Json),
        ],
        &[] as &[&Path],
    )?
    .commit(&[bytes, sidecar.into_bytes()])
}

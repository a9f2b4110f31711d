//! `NAME.raw` voxels with a `NAME.json` sidecar (SPEC §1):
//! `{"dims": [nx, ny, nz], "spacing": [sx, sy, sz], "dtype": "u8"|"u16"|"i16"|"f32", "endian": "little"|"big"}`.
//! The file's size is checked against the sidecar before anything is allocated.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::{Volume, VoxelData};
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
    let actual = std::fs::metadata(raw)
        .map_err(|e| Error::file(raw, format!("cannot read: {e}")))?
        .len();
    let json_path = sidecar_path(raw);
    let text = std::fs::read_to_string(&json_path)
        .map_err(|e| Error::file(&json_path, format!("cannot read the raw sidecar: {e}")))?;
    let sidecar: Sidecar = serde_json::from_str(&text)
        .map_err(|e| Error::file(&json_path, format!("malformed sidecar: {e}")))?;
    let bytes_per_voxel = match sidecar.dtype.as_str() {
        "u8" => 1,
        "u16" | "i16" => 2,
        "f32" => 4,
        other => {
            return Err(Error::file(
                &json_path,
                format!("dtype {other:?} is not one of u8, u16, i16, f32"),
            ))
        }
    };
    let big_endian = match sidecar.endian.as_deref() {
        None | Some("little") => false,
        Some("big") => true,
        Some(other) => {
            return Err(Error::file(
                &json_path,
                format!("endian {other:?} is not \"little\" or \"big\""),
            ))
        }
    };
    let [nx, ny, nz] = sidecar.dims;
    if sidecar
        .dims
        .iter()
        .any(|&d| d == 0 || d > u64::from(u32::MAX))
    {
        return Err(Error::file(
            &json_path,
            format!("dims {:?} must be positive 32-bit sizes", sidecar.dims),
        ));
    }
    let expected = nx
        .checked_mul(ny)
        .and_then(|v| v.checked_mul(nz))
        .and_then(|v| v.checked_mul(bytes_per_voxel))
        .ok_or_else(|| Error::file(&json_path, format!("dims {:?} overflow", sidecar.dims)))?;
    if actual != expected {
        return Err(Error::file(
            raw,
            format!(
                "holds {actual} bytes, the sidecar's dims {:?} of {} need {expected}",
                sidecar.dims, sidecar.dtype
            ),
        ));
    }
    let bytes = std::fs::read(raw).map_err(|e| Error::file(raw, format!("cannot read: {e}")))?;
    let data = decode(&bytes, &sidecar.dtype, big_endian);
    let spacing = sidecar.spacing.unwrap_or([1.0; 3]);
    Volume::new([nx as u32, ny as u32, nz as u32], spacing, data)
        .map_err(|e| Error::file(&json_path, e))
}

fn decode(bytes: &[u8], dtype: &str, big_endian: bool) -> VoxelData {
    fn words<const N: usize, T>(bytes: &[u8], big: bool, from: fn([u8; N]) -> T) -> Vec<T> {
        bytes
            .chunks_exact(N)
            .map(|c| {
                let mut w = [0u8; N];
                w.copy_from_slice(c);
                if big {
                    w.reverse();
                }
                from(w)
            })
            .collect()
    }
    match dtype {
        "u8" => VoxelData::U8(bytes.to_vec()),
        "u16" => VoxelData::U16(words(bytes, big_endian, u16::from_le_bytes)),
        "i16" => VoxelData::I16(words(bytes, big_endian, i16::from_le_bytes)),
        _ => VoxelData::F32(words(bytes, big_endian, f32::from_le_bytes)),
    }
}

/// Writes `volume` as `raw` plus its sidecar (little-endian).
pub fn save(volume: &Volume, raw: &Path) -> Result<()> {
    let [sx, sy, sz] = volume.spacing();
    let sidecar = format!(
        "{{\"dims\": {:?}, \"spacing\": [{sx}, {sy}, {sz}], \"dtype\": \"{}\", \"endian\": \"little\"}}\n",
        volume.dims(),
        volume.data().type_name()
    );
    let json_path = sidecar_path(raw);
    std::fs::write(&json_path, sidecar).map_err(|e| Error::file(&json_path, e))?;
    std::fs::write(raw, volume.data().as_bytes()).map_err(|e| Error::file(raw, e))
}

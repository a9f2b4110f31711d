//! Times the upload of a 256^3 u16 volume (staging copy, slabbed transfer, layout transitions):
//! `cargo run --release --example upload [-- SIDE]`.

use std::time::Instant;

use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::{Context, ContextDesc, Validation};

fn main() -> dvr::Result<()> {
    let side: u32 = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(256);
    let ctx = Context::new(&ContextDesc {
        validation: Validation::Off,
        ..ContextDesc::default()
    })?;
    let count = (side as usize).pow(3);
    let data = VoxelData::U16((0..count).map(|i| (i * 2654435761) as u16).collect());
    let volume = Volume::new([side; 3], [1.0; 3], data)?;
    let mut times = Vec::new();
    for _ in 0..7 {
        let start = Instant::now();
        let texture = VolumeTexture::upload(&ctx, &volume, UploadOptions::default())?;
        times.push(start.elapsed().as_secs_f64() * 1e3);
        drop(texture);
    }
    times.sort_by(f64::total_cmp);
    let mib = (count * 2) as f64 / (1 << 20) as f64;
    println!(
        "{side}^3 u16 ({mib:.0} MiB) on {}: median {:.1} ms, min {:.1} ms ({:.0} MiB/s)",
        ctx.device_name(),
        times[times.len() / 2],
        times[0],
        mib / (times[times.len() / 2] / 1e3)
    );
    Ok(())
}

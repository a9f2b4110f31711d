//! 3D volume upload: round trips for every voxel type and awkward sizes, slabbed uploads
//! larger than the staging budget, and typed errors for what the device cannot hold.

mod common;

use common::{with_context, Rng};
use dvr::volume::texture::{check_device_can_hold, TexelEncoding, UploadOptions, VolumeTexture};
use dvr::volume::{Volume, VoxelData};
use dvr::Error;

fn random_data(kind: &str, count: usize, rng: &mut Rng) -> VoxelData {
    match kind {
        "u8" => VoxelData::U8((0..count).map(|_| rng.next_u64() as u8).collect()),
        "u16" => VoxelData::U16((0..count).map(|_| rng.next_u64() as u16).collect()),
        "i16" => VoxelData::I16((0..count).map(|_| rng.next_u64() as i16).collect()),
        _ => VoxelData::F32(
            (0..count)
                .map(|_| (rng.unit() * 2000.0 - 1000.0) as f32)
                .collect(),
        ),
    }
}

fn round_trip(ctx: &dvr::vulkan::Context, dims: [u32; 3], kind: &str, budget: u64) {
    let count = dims.iter().map(|&d| d as usize).product();
    let mut rng = Rng::new(u64::from(dims[0] * 31 + dims[1] * 7 + dims[2]));
    let mut data = random_data(kind, count, &mut rng);
    // The extremes of each type must survive too.
    match &mut data {
        VoxelData::U8(v) => v[0] = u8::MAX,
        VoxelData::U16(v) => v[0] = u16::MAX,
        VoxelData::I16(v) => {
            v[0] = i16::MIN;
            if v.len() > 1 {
                v[1] = i16::MAX;
            }
        }
        VoxelData::F32(v) => v[0] = f32::MIN_POSITIVE,
    }
    let volume = Volume::new(dims, [1.0; 3], data.clone()).expect("valid volume");
    let options = UploadOptions {
        staging_budget: budget,
    };
    let texture = VolumeTexture::upload(ctx, &volume, options).expect("upload");
    let back = texture.read_back(ctx, options).expect("read back");
    assert!(
        back == data,
        "{kind} {dims:?} (budget {budget}) did not round-trip"
    );
}

#[test]
fn every_voxel_type_round_trips_at_odd_sizes() {
    with_context(|ctx| {
        for kind in ["u8", "u16", "i16", "f32"] {
            for dims in [[1, 1, 1], [7, 1, 300], [181, 217, 181]] {
                round_trip(ctx, dims, kind, 64 << 20);
            }
        }
    });
}

#[test]
fn uploads_larger_than_the_staging_budget_go_in_slabs() {
    with_context(|ctx| {
        // 181 * 2 bytes * 37 rows + 5: slabs end in the middle of a slice and of a row budget.
        let budget = 181 * 2 * 37 + 5;
        round_trip(ctx, [181, 217, 181], "u16", budget);
        round_trip(ctx, [7, 1, 300], "i16", 7 * 2 * 3);
        // One row per slab.
        round_trip(ctx, [33, 5, 9], "f32", 1);
        // Larger than the default 64 MiB budget: 272^3 f32 is 76 MiB.
        round_trip(ctx, [272, 272, 272], "f32", 64 << 20);
    });
}

#[test]
fn a_volume_the_device_cannot_hold_gives_a_typed_error() {
    with_context(|ctx| {
        let max = ctx.limits().max_image_dimension3_d;
        let too_long = Volume::new(
            [max + 1, 1, 1],
            [1.0; 3],
            VoxelData::U8(vec![0; max as usize + 1]),
        )
        .expect("valid volume");
        let result = VolumeTexture::upload(ctx, &too_long, UploadOptions::default());
        assert!(
            matches!(result, Err(Error::DeviceLimit { .. })),
            "a {}-voxel-long volume must be refused",
            max + 1
        );
        // More memory than the device has: checked before any allocation.
        let memory = ctx.device_local_bytes();
        let side = (max).min(4096);
        let slices =
            (memory / (u64::from(side) * u64::from(side) * 4) + 1).min(u64::from(max)) as u32;
        let encoding = TexelEncoding::of(&VoxelData::F32(Vec::new()));
        let bytes = u64::from(side) * u64::from(side) * u64::from(slices) * 4;
        if bytes > memory {
            let result = check_device_can_hold(ctx, [side, side, slices], &encoding);
            assert!(
                matches!(result, Err(Error::DeviceLimit { .. })),
                "{bytes} bytes on a device of {memory} must be refused, got {result:?}"
            );
        }
    });
}

/// A volume that changes over time: updates recorded into a host's frame through the staging
/// ring replace the voxels bit for bit; a volume of other dims, type or window is refused.
#[test]
fn recorded_updates_replace_the_voxels() {
    with_context(|ctx| {
        let dims = [9, 5, 7];
        let count = 9 * 5 * 7;
        for kind in ["u8", "u16", "i16", "f32"] {
            let mut rng = Rng::new(count as u64);
            let window = [-3.0, 300.0];
            let make = |data| {
                Volume::new(dims, [1.0; 3], data)
                    .and_then(|v| v.with_window(window))
                    .expect("volume")
            };
            let first = make(random_data(kind, count, &mut rng));
            let second = make(random_data(kind, count, &mut rng));
            let mut texture =
                VolumeTexture::upload(ctx, &first, UploadOptions::default()).expect("upload");
            let mut staging = texture.staging_ring(ctx, 2).expect("staging");
            ctx.submit_and_wait(|cmd| {
                // SAFETY: recording; nothing else uses the slot; everything outlives the wait.
                unsafe { texture.cmd_update(cmd, &mut staging, 1, &second) }
            })
            .expect("update");
            let back = texture
                .read_back(ctx, UploadOptions::default())
                .expect("read back");
            assert_eq!(back, *second.data(), "{kind}");
            let other_dims = Volume::new([9, 5, 1], [1.0; 3], random_data(kind, 45, &mut rng))
                .and_then(|v| v.with_window(window))
                .expect("volume");
            let refused = ctx.submit_and_wait(|cmd| {
                // SAFETY: as above; the update is refused before recording anything.
                unsafe { texture.cmd_update(cmd, &mut staging, 0, &other_dims) }
            });
            assert!(matches!(refused, Err(Error::Invalid(_))), "{kind}");
            let past_ring = ctx.submit_and_wait(|cmd| {
                // SAFETY: as above.
                unsafe { texture.cmd_update(cmd, &mut staging, 2, &second) }
            });
            assert!(matches!(past_ring, Err(Error::Invalid(_))), "{kind}");
        }
    });
}

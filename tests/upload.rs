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
        ..UploadOptions::default()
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

/// A bricked volume's pool, sampled through its page table at the single image's texture
/// coordinates, gives what the single image gives: the same texels at the same fractional
/// position, so the filter weighs them alike, for every voxel type, brick sizes 8 to 64 on a
/// volume no axis of which is a multiple of them, at random points, on and beside every brick
/// face, at the volume's edges and past them (clamped), and one voxel either side of each
/// (where central differences sample). What may differ is the rounding of the coordinate:
/// a few units in the last place of an f32 position, which a device with `b` sub-texel bits
/// can turn into one step of its weights, `2^-b` of the difference between neighbours
/// (at most the whole range, 1), and an 8-bit volume filtered in 8 bits one unit more.
#[test]
fn a_bricked_pool_samples_what_the_single_image_does() {
    use dvr::probe::{sample_bricked, sample_volume};
    use dvr::volume::bricks::BrickSize;
    use dvr::volume::pool::BrickPool;
    with_context(|ctx| {
        let dims = [37u32, 20, 11];
        let count = dims.iter().map(|&d| d as usize).product();
        let bits = ctx.limits().sub_texel_precision_bits;
        let mut rng = Rng::new(28);
        // Points: random, then along each axis every brick face of 8 and its neighbours, the
        // edges and past them, each also one voxel either side.
        let mut points: Vec<[f32; 3]> = (0..2000)
            .map(|_| [rng.unit(), rng.unit(), rng.unit()].map(|c| (c * 1.1 - 0.05) as f32))
            .collect();
        for axis in 0..3 {
            let n = dims[axis] as f64;
            let faces = (0..=dims[axis] / 8).map(|b| f64::from(b * 8));
            for face in faces {
                for offset in [-1.0, -0.5, -1e-3, 0.0, 1e-3, 0.5, 1.0] {
                    for shift in [-1.0, 0.0, 1.0] {
                        let mut t = [rng.unit(), rng.unit(), rng.unit()];
                        t[axis] = (face + offset + shift + 0.5) / n;
                        points.push(t.map(|c| c as f32));
                    }
                }
            }
        }
        for kind in ["u8", "u16", "i16", "f32"] {
            let data = random_data(kind, count, &mut rng);
            let volume = Volume::new(dims, [1.0, 0.7, 1.3], data).expect("volume");
            let texture = VolumeTexture::upload(ctx, &volume, UploadOptions::default())
                .expect("single image");
            let single = sample_volume(ctx, &texture, &points).expect("probe");
            // The texel values' range, to scale the bound for types not normalised to [0, 1].
            let range = single.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1.0);
            let eight_bit = if kind == "u8" { 1.0 / 255.0 } else { 0.0 };
            let bound = range * (0.5f32.powi(bits as i32) + 1e-4) + eight_bit;
            for size in [8, 16, 64] {
                let pool = BrickPool::upload(ctx, &volume, BrickSize::new(size).expect("size"))
                    .expect("pool");
                let bricked = sample_bricked(ctx, &pool, &points).expect("probe");
                let (worst, at) = single
                    .iter()
                    .zip(&bricked)
                    .enumerate()
                    .map(|(i, (s, b))| ((s - b.expect("every brick resident")).abs(), i))
                    .fold((0.0f32, 0), |w, d| if d.0 > w.0 { d } else { w });
                println!(
                    "{kind} bricks of {size}: worst difference {worst:e} at {:?}",
                    points[at]
                );
                assert!(
                    worst <= bound,
                    "{kind} bricks of {size}: {} through the pool, {} from the single image at {:?} (bound {bound})",
                    bricked[at].unwrap_or(f32::NAN),
                    single[at],
                    points[at]
                );
            }
        }
    });
}

/// A pool holding a few bricks in scrambled slots derives the same gradients inside each slot
/// (its owned voxels and one voxel of halo either side, what samples read) as the single
/// image does at those voxels.
#[test]
fn gradients_over_a_partly_loaded_pool_are_the_single_images() {
    use dvr::volume::bricks::BrickSize;
    use dvr::volume::gradient::GradientVolume;
    use dvr::vulkan::staging::read_back_sampled;
    with_context(|ctx| {
        let dims = [24u32, 20, 17];
        let count = dims.iter().product::<u32>() as usize;
        let data = (0..count as u32)
            .map(|i| ((i.wrapping_mul(2_654_435_761) >> 24) as f32) / 255.0)
            .collect();
        let volume = Volume::new(dims, [1.0; 3], VoxelData::F32(data)).expect("volume");
        let single = VolumeTexture::upload(ctx, &volume, UploadOptions::default()).expect("up");
        let size = BrickSize::new(8).expect("size");
        let options = UploadOptions {
            bricks: Some(size),
            pool_slots: Some(8),
            ..UploadOptions::default()
        };
        let mut bricked = VolumeTexture::upload(ctx, &volume, options).expect("pool");
        let loaded = [17u64, 0, 5, 26, 11, 9, 2, 23];
        let pool = bricked.bricks_mut().expect("bricked");
        pool.load(ctx, &volume, &loaded).expect("load");
        let read = |texture: &VolumeTexture| {
            let g = GradientVolume::compute(ctx, texture).expect("gradients");
            let bytes = read_back_sampled(ctx, g.image(), 8, 1 << 20).expect("read back");
            let e = g.image().extent();
            let halves: Vec<half::f16> = bytemuck::cast_slice(&bytes).to_vec();
            (halves, [e.width, e.height, e.depth])
        };
        let (expected, _) = read(&single);
        let (actual, pool_dims) = read(&bricked);
        let pool = bricked.bricks().expect("bricked");
        let grid = pool.layout().levels()[0];
        let slots = pool_dims.map(|n| n / size.stored());
        for (slot, &brick) in pool.resident().iter().enumerate() {
            let slot = slot as u32;
            let corner = [
                slot % slots[0],
                slot / slots[0] % slots[1],
                slot / (slots[0] * slots[1]),
            ]
            .map(|s| s * size.stored());
            let b = grid.brick_at(brick);
            for z in 1..size.stored() - 1 {
                for y in 1..size.stored() - 1 {
                    for x in 1..size.stored() - 1 {
                        let voxel: [i64; 3] = std::array::from_fn(|a| {
                            i64::from(b[a] * 8) - 2 + i64::from([x, y, z][a])
                        });
                        if (0..3).any(|a| voxel[a] < 0 || voxel[a] >= i64::from(dims[a])) {
                            continue;
                        }
                        let v = voxel.map(|n| n as usize);
                        let at = |i: usize| {
                            let from = ((v[2] * dims[1] as usize + v[1]) * dims[0] as usize + v[0])
                                * 4
                                + i;
                            expected[from].to_f32()
                        };
                        let p = [corner[0] + x, corner[1] + y, corner[2] + z].map(|n| n as usize);
                        let to = ((p[2] * pool_dims[1] as usize + p[1]) * pool_dims[0] as usize
                            + p[0])
                            * 4;
                        for i in 0..4 {
                            let got = actual[to + i].to_f32();
                            assert!(
                                (got - at(i)).abs() <= 1e-3 * at(i).abs().max(1.0),
                                "brick {b:?} slot {slot} stored {:?} channel {i}: {got} against {}",
                                [x, y, z],
                                at(i)
                            );
                        }
                    }
                }
            }
        }
    });
}

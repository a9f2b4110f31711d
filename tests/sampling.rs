//! Sampling the uploaded textures on the GPU through the renderers' own samplers and comparing
//! with the CPU: trilinear reconstruction of the 3D image (docs/MODEL.md §1) and the transfer-function
//! table against docs/MODEL.md §2's piecewise-linear function.

mod common;

use ash::vk;
use common::{with_context, Rng};
use dvr::probe::{sample_table, sample_volume};
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::transfer::TransferFunction;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::{Volume, VoxelData};

/// CPU trilinear interpolation of texels (clamp-to-edge, centres at (i + 0.5) / n), returning
/// the value and the spread (max - min) of the eight texels it mixes.
fn trilinear(texels: &[f64], dims: [u32; 3], t: [f64; 3]) -> (f64, f64) {
    let mut i0 = [0usize; 3];
    let mut i1 = [0usize; 3];
    let mut f = [0.0; 3];
    for a in 0..3 {
        let n = dims[a] as f64;
        let x = (t[a] * n - 0.5).clamp(0.0, n - 1.0);
        i0[a] = x.floor() as usize;
        i1[a] = (i0[a] + 1).min(dims[a] as usize - 1);
        f[a] = x - i0[a] as f64;
    }
    let at =
        |x: usize, y: usize, z: usize| texels[(z * dims[1] as usize + y) * dims[0] as usize + x];
    let mut value = 0.0;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for corner in 0..8 {
        let pick = |a: usize| {
            if corner & (1 << a) != 0 {
                (i1[a], f[a])
            } else {
                (i0[a], 1.0 - f[a])
            }
        };
        let ((x, wx), (y, wy), (z, wz)) = (pick(0), pick(1), pick(2));
        let v = at(x, y, z);
        value += v * wx * wy * wz;
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (value, hi - lo)
}

#[test]
fn the_3d_image_reconstructs_trilinearly() {
    with_context(|ctx| {
        let bits = ctx.limits().sub_texel_precision_bits;
        // Filter weights are quantised to `bits` bits: each of the three lerps can be off by
        // 2^-bits of its span, so |error| <= 3 * 2^-bits * spread + the format's rounding.
        let weight_error = 3.0 * 0.5f64.powi(bits as i32);
        let dims = [13, 9, 21];
        let count = (dims[0] * dims[1] * dims[2]) as usize;
        let mut rng = Rng::new(7);
        let cases = [
            (
                "u8",
                VoxelData::U8((0..count).map(|_| rng.next_u64() as u8).collect()),
                255.0,
                0.0,
                0.5 / 255.0,
            ),
            (
                "u16",
                VoxelData::U16((0..count).map(|_| rng.next_u64() as u16).collect()),
                65535.0,
                0.0,
                0.5 / 65535.0,
            ),
            (
                "i16",
                VoxelData::I16((0..count).map(|_| rng.next_u64() as i16).collect()),
                65535.0,
                -32768.0,
                0.5 / 65535.0,
            ),
            (
                "f32",
                VoxelData::F32((0..count).map(|_| rng.unit() as f32).collect()),
                1.0,
                0.0,
                1e-6,
            ),
        ];
        for (kind, data, scale, offset, format_error) in cases {
            let volume = Volume::new(dims, [1.0; 3], data.clone()).expect("volume");
            let texture =
                VolumeTexture::upload(ctx, &volume, UploadOptions::default()).expect("upload");
            // The texel values the GPU holds, in the sampler's units.
            let texels: Vec<f64> = (0..count)
                .map(|i| (data.value(i) - offset) / scale)
                .collect();
            let mut points = Vec::new();
            for k in 0..dims[2] {
                for j in 0..dims[1] {
                    for i in 0..dims[0] {
                        points.push(
                            [i, j, k]
                                .map(|v| v as f64)
                                .iter()
                                .zip(dims)
                                .map(|(&v, n)| (v + 0.5) / n as f64)
                                .collect::<Vec<_>>(),
                        );
                    }
                }
            }
            let centres = points.len();
            for _ in 0..20_000 {
                // Between centres, and a margin outside [0,1] for clamp-to-edge.
                points.push((0..3).map(|_| rng.unit() * 1.2 - 0.1).collect());
            }
            let coords: Vec<[f32; 3]> = points
                .iter()
                .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
                .collect();
            let gpu = sample_volume(ctx, &texture, &coords).expect("probe");
            let (mut worst_centre, mut worst_between, mut worst_ratio) = (0.0f64, 0.0f64, 0.0f64);
            for (n, (p, &g)) in points.iter().zip(&gpu).enumerate() {
                // The probe sees the f32 coordinate, so the CPU does too.
                let t = [
                    coords[n][0] as f64,
                    coords[n][1] as f64,
                    coords[n][2] as f64,
                ];
                let _ = p;
                let (expected, spread) = trilinear(&texels, dims, t);
                let error = (f64::from(g) - expected).abs();
                // Filtering may round its result to the format's precision (llvmpipe filters
                // UNORM8 in 8-bit fixed point): allow one unit in the last place, 2 * format_error.
                let bound = weight_error * spread + 2.0 * format_error + 1e-6;
                if n < centres {
                    worst_centre = worst_centre.max(error);
                    assert!(
                        error <= format_error + 1e-6,
                        "{kind}: centre {n} off by {error}"
                    );
                } else {
                    worst_between = worst_between.max(error);
                    worst_ratio = worst_ratio.max(error / bound);
                    assert!(error <= bound, "{kind}: {t:?} off by {error} > {bound}");
                }
            }
            println!("{kind}: max error at centres {worst_centre:.3e}, between {worst_between:.3e} ({:.0}% of the bound, {bits} sub-texel bits)", worst_ratio * 100.0);
        }
    });
}

#[test]
fn the_transfer_table_matches_the_piecewise_linear_function() {
    with_context(|ctx| {
        let tf = TransferFunction::from_rows(
            &[
                [0.0, 0.0, 0.0, 0.0, 0.0],
                [0.2, 1.0, 0.5, 0.0, 0.0],
                [0.25, 0.9, 0.8, 0.1, 0.3],
                [0.6, 0.2, 0.3, 0.9, 0.02],
                [0.61, 1.0, 1.0, 1.0, 1.0],
                [1.0, 0.5, 1.0, 0.25, 1.0],
            ],
            1.0 / 256.0,
        )
        .expect("valid TF");
        let mut table = TransferTexture::new(ctx, &tf, table_size_for(ctx)).expect("table");
        let n = table.size();
        let lookups: Vec<f64> = (0..=20_000).map(|i| f64::from(i) / 20_000.0).collect();
        let coordinates: Vec<f32> = lookups
            .iter()
            .map(|s| ((s * f64::from(n - 1) + 0.5) / f64::from(n)) as f32)
            .collect();
        // Bound: interpolating the table is exact on linear pieces; in a table cell holding a
        // control point the error is at most |slope jump| * h / 4 (h = 1/(N-1)), plus the filter
        // weights' rounding to subTexelPrecisionBits of the cell's change (slope * h). The
        // steepest piece here has slope 98 (0.6 to 0.61): below half an 8-bit step with 16384
        // entries. In cells next to a = 1 the stored optical depth is huge, so alpha is only
        // checked away from those cells.
        let h = 1.0 / f64::from(n - 1);
        let weight_step = 0.5f64.powi(ctx.limits().sub_texel_precision_bits as i32);
        let bound = 98.0 * h * (0.25 + weight_step) + 1e-6;
        println!("table of {n} entries: bound {bound:.3e}");
        // Then an update without touching anything else: the same function with colours swapped.
        let swapped: Vec<[f64; 5]> = tf
            .points()
            .iter()
            .map(|p| [p.x, p.rgba[2], p.rgba[1], p.rgba[0], p.rgba[3]])
            .collect();
        let swapped = TransferFunction::from_rows(&swapped, tf.opacity_unit()).expect("valid");
        for (label, expected_tf) in [("first", &tf), ("after update", &swapped)] {
            if label != "first" {
                table.update(ctx, expected_tf).expect("update");
            }
            let gpu = sample_table(ctx, &table, &coordinates).expect("probe");
            let (mut worst_rgb, mut worst_alpha) = (0.0f64, 0.0f64);
            for (&s, g) in lookups.iter().zip(&gpu) {
                let expected = expected_tf.evaluate(s);
                for c in 0..3 {
                    worst_rgb = worst_rgb.max((f64::from(g[c]) - expected[c]).abs());
                }
                let near_opaque = expected_tf.evaluate((s - h).max(0.0))[3] > 0.999
                    || expected_tf.evaluate((s + h).min(1.0))[3] > 0.999;
                if !near_opaque {
                    let alpha = 1.0 - (-f64::from(g[3])).exp();
                    worst_alpha = worst_alpha.max((alpha - expected[3]).abs());
                }
            }
            println!(
                "{label}: max |rgb error| {worst_rgb:.3e}, max |alpha error| {worst_alpha:.3e}"
            );
            assert!(worst_rgb <= bound, "{label}: rgb error {worst_rgb}");
            assert!(worst_alpha <= bound, "{label}: alpha error {worst_alpha}");
            // Opaque stays opaque: a = 1 is stored as an optical depth that saturates.
            let last = gpu.last().expect("samples");
            assert!(
                last[3] > 1.0e4,
                "a = 1 must be stored as a huge optical depth, got {}",
                last[3]
            );
        }
        let format = table.image().format();
        assert!(
            format == vk::Format::R32G32B32A32_SFLOAT || format == vk::Format::R16G16B16A16_SFLOAT
        );
    });
}

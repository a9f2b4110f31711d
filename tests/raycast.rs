//! Single-pass ray casting against closed forms and the CPU reference: termination, skipping,
//! jitter and shading.

mod common;

use common::{
    assert_close_to_reference, assert_images_close, look_at, measure, ml_tf, setup, with_context,
    Bounds, ImageError, Setup,
};
use dvr::camera::{intersect_box, Camera, Projection};
use dvr::headless::offscreen::render_frame;
use dvr::model::Compositing;
use dvr::model::Gradients;
use dvr::model::Sampling;
use dvr::model::ShadingModel;
use dvr::output::FloatImage;
use dvr::reference::{render_reference, ReferenceOptions};
use dvr::render::raycast::{CastOptions, MultipassRaycaster, Raycaster};
use dvr::render::skipping::{BrickGrid, DEFAULT_BRICK_SIZE, VISIBLE};
use dvr::render::{FrameSettings, Renderer};
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::TransferFunction;
use dvr::volume::synthetic::{generate, Synthetic};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::Context;
use glam::DVec3;

const BACKGROUND: [f64; 3] = [0.1, 0.2, 0.3];

#[derive(Clone, Copy)]
struct Cast {
    compositing: Compositing,
    shading: Option<(ShadingModel, Gradients)>,
    skipping: bool,
    step: f64,
    termination: f64,
    jitter: Option<u32>,
}

impl Cast {
    fn plain(compositing: Compositing, step: f64) -> Self {
        Self {
            compositing,
            shading: None,
            skipping: false,
            step,
            termination: 1.0,
            jitter: None,
        }
    }
}

fn cast(ctx: &Context, setup: &Setup, camera: Camera, c: Cast) -> FloatImage {
    let options = CastOptions {
        compositing: c.compositing,
        framebuffer: TargetFormat::Rgba32F,
        shading: c.shading,
        empty_space_skipping: c.skipping,
        classify: dvr::render::Classify::Post,
    };
    let target =
        RenderTarget::new(ctx, camera.width, camera.height, TargetFormat::Rgba32F).expect("target");
    let mut caster = Raycaster::new(ctx, (&setup.texture, &setup.table), options, &target.desc())
        .expect("caster");
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        caster
            .prepare(
                0,
                &FrameSettings {
                    early_termination: c.termination,
                    jitter_seed: c.jitter,
                    ..FrameSettings::new(&camera, Sampling::Step(c.step))
                },
            )
            .expect("prepare")
    };
    // SAFETY: the textures outlive the call; the target matches the renderer.
    unsafe { render_frame(ctx, &caster, &target, BACKGROUND) }
        .expect("render")
        .image
}

fn reference(setup: &Setup, tf: &TransferFunction, camera: &Camera, c: Cast) -> FloatImage {
    render_reference(
        &setup.volume,
        tf,
        camera,
        c.compositing,
        &reference_options(c),
    )
    .expect("reference")
}

fn reference_options(c: Cast) -> ReferenceOptions {
    ReferenceOptions {
        step: 1.0 / 1024.0,
        background: BACKGROUND,
        shading: c.shading.map(|(model, _)| model),
        shadow: None,
        opaque: Vec::new(),
        weight_precision: None,
        table_size: None,
        precomputed_gradients: false,
        pre_classified: None,
        end_shift: 0.0,
        step_axis: None,
        phase: 0.0,
    }
}

fn bounds(threshold: f64, rmse: f64) -> Bounds {
    Bounds {
        threshold,
        max_failing_pixels: 0,
        rmse,
        alpha: true,
    }
}

#[test]
fn uniform_volume_matches_the_closed_form_exactly() {
    with_context(|ctx| {
        let rgb = [0.9, 0.6, 0.3];
        let tf = TransferFunction::from_rows(
            &[
                [0.0, rgb[0], rgb[1], rgb[2], 0.02],
                [1.0, rgb[0], rgb[1], rgb[2], 0.02],
            ],
            1.0 / 256.0,
        )
        .expect("tf");
        let kappa = tf.extinction(1.0);
        let volume = Volume::new([8, 6, 5], [1.0; 3], VoxelData::F32(vec![1.0; 240]))
            .and_then(|v| v.with_window([0.0, 1.0]))
            .expect("volume");
        let setup = setup(ctx, volume, &tf);
        let half = setup.volume.half_extent();
        let cameras = [
            (
                "ortho",
                look_at(
                    [1.3, 0.9, 2.0],
                    [0.0; 3],
                    Projection::Orthographic { height: 1.4 },
                    64,
                ),
            ),
            (
                "persp",
                look_at(
                    [1.1, -0.8, 1.9],
                    [0.0; 3],
                    Projection::Perspective { fov_y: 40.0 },
                    64,
                ),
            ),
            (
                "inside",
                look_at(
                    [0.1, 0.05, 0.2],
                    [-1.0, -0.3, -0.4],
                    Projection::Perspective { fov_y: 70.0 },
                    64,
                ),
            ),
        ];
        for (name, cam) in cameras {
            // The segments tile each ray's span exactly, so a constant volume has no quadrature
            // error at any step: only fp32 accumulation remains.
            for step in [1.0 / 37.0, 1.0 / 256.0] {
                for compositing in [Compositing::Under, Compositing::XRay] {
                    let image = cast(ctx, &setup, cam, Cast::plain(compositing, step));
                    let mut expected = FloatImage::filled(64, 64, [0.0; 4]);
                    for py in 0..64 {
                        for px in 0..64 {
                            let length =
                                intersect_box(&cam.ray(px, py), half).map_or(0.0, |(a, b)| b - a);
                            let t = (-kappa * length).exp();
                            let pixel: [f64; 4] = match compositing {
                                Compositing::XRay => [
                                    t * BACKGROUND[0],
                                    t * BACKGROUND[1],
                                    t * BACKGROUND[2],
                                    1.0 - t,
                                ],
                                _ => std::array::from_fn(|c| {
                                    if c == 3 {
                                        1.0 - t
                                    } else {
                                        rgb[c] * (1.0 - t) + t * BACKGROUND[c]
                                    }
                                }),
                            };
                            expected.pixels[(py * 64 + px) as usize] = pixel.map(|v| v as f32);
                        }
                    }
                    let label = format!(
                        "rc-closed-{name}-{}-{}",
                        compositing.name(),
                        (1.0 / step).round()
                    );
                    assert_images_close(&label, &image, &expected, &bounds(1e-4, 2e-5));
                }
            }
        }
    });
}

fn sphere_tf() -> TransferFunction {
    TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.2, 0.2, 0.4, 1.0, 0.0],
            [0.3, 0.2, 0.4, 1.0, 0.02],
            [0.6, 1.0, 0.7, 0.2, 0.08],
            [1.0, 1.0, 1.0, 1.0, 0.4],
        ],
        1.0 / 256.0,
    )
    .expect("tf")
}

fn persp() -> Camera {
    look_at(
        [1.2, 0.7, 1.8],
        [0.0; 3],
        Projection::Perspective { fov_y: 35.0 },
        96,
    )
}

fn ortho() -> Camera {
    look_at(
        [-1.0, 1.4, 1.5],
        [0.0; 3],
        Projection::Orthographic { height: 1.3 },
        96,
    )
}

fn inside() -> Camera {
    look_at(
        [0.05, 0.1, 0.15],
        [-0.5, -0.2, -1.0],
        Projection::Perspective { fov_y: 75.0 },
        96,
    )
}

fn compare(
    ctx: &Context,
    label: &str,
    setup: &Setup,
    tf: &TransferFunction,
    cam: Camera,
    c: Cast,
    b: Bounds,
) -> ImageError {
    let image = cast(ctx, setup, cam, c);
    let expected = reference(setup, tf, &cam, c);
    let precomputed = matches!(c.shading, Some((_, Gradients::Precomputed)));
    assert_close_to_reference(
        ctx,
        label,
        (&image, &expected),
        (&setup.volume, tf, &cam, c.compositing),
        (&reference_options(c), precomputed),
        &b,
    )
}

#[test]
fn the_caster_matches_the_reference() {
    with_context(|ctx| {
        let sphere = setup(
            ctx,
            generate(Synthetic::Sphere, [48, 48, 48]).expect("sphere"),
            &sphere_tf(),
        );
        let ml = setup(
            ctx,
            generate(Synthetic::MarschnerLobb, [41, 41, 41]).expect("ml"),
            &ml_tf(),
        );
        let step = 1.0 / 256.0;
        // Bounds are about three times what was measured on lavapipe.
        for (label, s, tf, cam, compositing, b) in [
            (
                "rc-sphere-persp",
                &sphere,
                sphere_tf(),
                persp(),
                Compositing::Under,
                bounds(2e-4, 2e-5),
            ),
            (
                "rc-sphere-inside",
                &sphere,
                sphere_tf(),
                inside(),
                Compositing::Under,
                bounds(5e-4, 1.5e-4),
            ),
            (
                "rc-sphere-mip",
                &sphere,
                sphere_tf(),
                ortho(),
                Compositing::Mip,
                bounds(2e-3, 5e-5),
            ),
            (
                "rc-ml-persp",
                &ml,
                ml_tf(),
                persp(),
                Compositing::Under,
                bounds(0.035, 3e-3),
            ),
            (
                "rc-ml-ortho-xray",
                &ml,
                ml_tf(),
                ortho(),
                Compositing::XRay,
                bounds(0.04, 2.5e-3),
            ),
            (
                "rc-ml-inside",
                &ml,
                ml_tf(),
                inside(),
                Compositing::Under,
                bounds(0.035, 3e-3),
            ),
        ] {
            compare(ctx, label, s, &tf, cam, Cast::plain(compositing, step), b);
        }
    });
}

#[test]
fn shading_matches_the_reference_with_both_gradient_sources() {
    with_context(|ctx| {
        let tf = sphere_tf();
        let sphere = setup(
            ctx,
            generate(Synthetic::Sphere, [48, 48, 48]).expect("sphere"),
            &tf,
        );
        let headlight = ShadingModel {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.2,
            shininess: 32.0,
            towards_light: None,
        };
        let side_light = ShadingModel {
            towards_light: Some(DVec3::new(1.0, 1.0, 0.3).normalize()),
            ..headlight
        };
        for (label, model, gradients, cam, b) in [
            (
                "rc-shaded-fly",
                headlight,
                Gradients::OnTheFly,
                persp(),
                bounds(2e-3, 2e-4),
            ),
            (
                "rc-shaded-side",
                side_light,
                Gradients::OnTheFly,
                ortho(),
                bounds(2e-3, 2e-4),
            ),
            (
                "rc-shaded-inside",
                headlight,
                Gradients::OnTheFly,
                inside(),
                bounds(2e-3, 3e-4),
            ),
            // Interpolated precomputed gradients differ from gradients at the sample, and are
            // stored in half floats: a looser bound (measured 1.0e-4 max, 7.6e-6 RMSE).
            (
                "rc-shaded-precomputed",
                headlight,
                Gradients::Precomputed,
                persp(),
                bounds(1e-3, 5e-5),
            ),
        ] {
            let c = Cast {
                shading: Some((model, gradients)),
                ..Cast::plain(Compositing::Under, 1.0 / 256.0)
            };
            compare(ctx, label, &sphere, &tf, cam, c, b);
        }
    });
}

#[test]
fn early_termination_and_empty_space_skipping_change_little() {
    with_context(|ctx| {
        // The sphere's core is nearly opaque, so termination at 0.99 really stops rays.
        let tf = sphere_tf();
        let ml = setup(
            ctx,
            generate(Synthetic::Sphere, [48, 48, 48]).expect("sphere"),
            &tf,
        );
        let base = Cast::plain(Compositing::Under, 1.0 / 256.0);
        let full = cast(ctx, &ml, persp(), base);
        // Stopping at opacity 0.99 drops at most T * (max c + max bg) <= 0.01 * 1.3 per channel.
        let terminated = cast(
            ctx,
            &ml,
            persp(),
            Cast {
                termination: 0.99,
                ..base
            },
        );
        let e = assert_images_close("rc-termination", &terminated, &full, &bounds(0.013, 0.013));
        println!("termination 0.99 vs off: {e:?}");
        assert!(e.max_abs > 0.0, "some rays must have been stopped");
        // Skipping only jumps over samples that contribute nothing: the same image.
        for (label, c) in [
            (
                "rc-skipping",
                Cast {
                    skipping: true,
                    ..base
                },
            ),
            (
                "rc-skipping-terminated",
                Cast {
                    skipping: true,
                    termination: 0.99,
                    ..base
                },
            ),
        ] {
            let skipped = cast(ctx, &ml, persp(), c);
            let reference = if c.termination < 1.0 {
                &terminated
            } else {
                &full
            };
            assert_images_close(label, &skipped, reference, &bounds(1e-5, 1e-6));
        }
        let inside_full = cast(ctx, &ml, inside(), base);
        let inside_skipped = cast(
            ctx,
            &ml,
            inside(),
            Cast {
                skipping: true,
                ..base
            },
        );
        assert_images_close(
            "rc-skipping-inside",
            &inside_skipped,
            &inside_full,
            &bounds(1e-5, 1e-6),
        );
    });
}

#[test]
fn brick_flags_follow_the_transfer_function() {
    with_context(|ctx| {
        let tf = ml_tf();
        let volume = generate(Synthetic::MarschnerLobb, [41, 41, 41]).expect("ml");
        let mut ml = setup(ctx, volume, &tf);
        let options = CastOptions {
            compositing: Compositing::Under,
            framebuffer: TargetFormat::Rgba32F,
            shading: None,
            empty_space_skipping: true,
            classify: dvr::render::Classify::Post,
        };
        let target = RenderTarget::new(ctx, 8, 8, TargetFormat::Rgba32F).expect("target");
        let mut caster =
            Raycaster::new(ctx, (&ml.texture, &ml.table), options, &target.desc()).expect("caster");
        // The CPU's view of the same grid: min-max with a one-voxel apron, visible where the
        // function's largest opacity over the range is positive.
        let cpu_flags = |tf: &TransferFunction| -> Vec<bool> {
            let grid = caster.bricks().expect("skipping on").grid();
            let size = caster.bricks().expect("skipping on").brick_size();
            let dims = ml.volume.dims();
            let mut flags = Vec::new();
            for bz in 0..grid[2] {
                for by in 0..grid[1] {
                    for bx in 0..grid[0] {
                        let range = |b: u32, n: u32| {
                            (b * size).saturating_sub(1)..=((b + 1) * size).min(n - 1)
                        };
                        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                        for k in range(bz, dims[2]) {
                            for j in range(by, dims[1]) {
                                for i in range(bx, dims[0]) {
                                    let s = ml.volume.scalar(i, j, k);
                                    lo = lo.min(s);
                                    hi = hi.max(s);
                                }
                            }
                        }
                        flags.push(tf.max_opacity(lo, hi) > 0.0);
                    }
                }
            }
            flags
        };
        let gpu = caster
            .bricks()
            .expect("skipping on")
            .visible()
            .expect("flags");
        let cpu = cpu_flags(&tf);
        // The GPU decides per scalar bin (1/256 wide), so it may keep a brick the CPU finds
        // empty, never the reverse.
        let missed = gpu.iter().zip(&cpu).filter(|(g, c)| !**g && **c).count();
        let extra = gpu.iter().zip(&cpu).filter(|(g, c)| **g && !**c).count();
        println!(
            "bricks: {} visible on the GPU, {} on the CPU, {extra} conservative extras",
            gpu.iter().filter(|v| **v).count(),
            cpu.iter().filter(|v| **v).count()
        );
        assert_eq!(missed, 0, "a visible brick was flagged empty");
        assert!(
            extra <= gpu.len() / 20,
            "too conservative: {extra} extra bricks"
        );
        // Each brick holds its Chebyshev distance to the nearest brick of the other kind, with
        // VISIBLE set for a visible one, by brute force.
        let grid = caster.bricks().expect("skipping on").grid();
        let distances = caster
            .bricks()
            .expect("skipping on")
            .distances()
            .expect("distances");
        let coordinates = |n: u32| (n % grid[0], n / grid[0] % grid[1], n / (grid[0] * grid[1]));
        let expected: Vec<u32> = (0..gpu.len() as u32)
            .map(|n| {
                let (i, j, k) = coordinates(n);
                let nearest = (0..gpu.len() as u32)
                    .filter(|&m| gpu[m as usize] != gpu[n as usize])
                    .map(|m| {
                        let (a, b, c) = coordinates(m);
                        i.abs_diff(a).max(j.abs_diff(b)).max(k.abs_diff(c))
                    })
                    .min()
                    .unwrap_or(65535);
                if gpu[n as usize] {
                    VISIBLE | nearest
                } else {
                    nearest
                }
            })
            .collect();
        assert_eq!(distances.len(), expected.len());
        let wrong: Vec<usize> = (0..expected.len())
            .filter(|&n| distances[n] != expected[n])
            .collect();
        assert!(
            wrong.is_empty(),
            "{} bricks' distances differ from the brute-force transform (first: brick {:?}, {} for {})",
            wrong.len(),
            wrong.first(),
            wrong.first().map_or(0, |&n| distances[n]),
            wrong.first().map_or(0, |&n| expected[n])
        );
        let farthest = |visible: bool| {
            expected
                .iter()
                .filter(|&&d| (d & VISIBLE != 0) == visible)
                .map(|d| d & (VISIBLE - 1))
                .max()
                .unwrap_or(0)
        };
        println!(
            "distances up to {} bricks from empty to visible, {} from visible to empty (grid {grid:?})",
            farthest(false),
            farthest(true)
        );
        assert!(
            farthest(false) > 1 && farthest(true) > 1,
            "the test should see cubes wider than one brick"
        );
        // A function that is transparent everywhere: every brick empty; an opaque one: none;
        // updated and recomputed headless, and recorded into one frame as a host does.
        let mut staging = ml.table.staging_ring(ctx, 1).expect("staging");
        for (recorded, alpha, expect_visible) in [
            (false, 0.0, false),
            (false, 0.5, true),
            (true, 0.0, false),
            (true, 0.5, true),
        ] {
            let rows = [[0.0, 1.0, 1.0, 1.0, alpha], [1.0, 1.0, 1.0, 1.0, alpha]];
            let changed = TransferFunction::from_rows(&rows, 1.0 / 256.0).expect("tf");
            if recorded {
                ctx.submit_and_wait(|cmd| {
                    // SAFETY: recording; the slot is free; everything outlives the wait.
                    unsafe {
                        ml.table.cmd_update(cmd, &mut staging, 0, &changed)?;
                        caster.cmd_transfer_changed(cmd);
                    }
                    Ok(())
                })
                .expect("recorded update");
            } else {
                ml.table.update(ctx, &changed).expect("update");
                // SAFETY: the table and volume outlive the call.
                unsafe { caster.transfer_changed() }.expect("recompute");
            }
            let flags = caster
                .bricks()
                .expect("skipping on")
                .visible()
                .expect("flags");
            assert!(
                flags.iter().all(|&v| v == expect_visible),
                "after the update (recorded: {recorded}) every brick is {expect_visible}"
            );
        }
    });
}

/// A reproducible sequence in [0, 1).
fn uniform_sequence(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// minmax.comp's columns and x apron give each brick's range over its window, computed here by
/// brute force: extents that are not multiples of the brick, bricks of 1, 3 and 4, and grids
/// that span several of its runs along z. f32 voxels are their texels bit for bit, so the
/// ranges compare exactly.
#[test]
fn brick_min_max_matches_brute_force_on_uneven_grids() {
    with_context(|ctx| {
        let dims = [23u32, 10, 70];
        let mut random = uniform_sequence(7);
        let voxels: Vec<f32> = (0..dims.iter().product::<u32>())
            .map(|_| random() as f32)
            .collect();
        let volume = Volume::new(dims, [1.0; 3], VoxelData::F32(voxels.clone())).expect("volume");
        let grey = setup(ctx, volume, &ml_tf());
        for size in [1u32, 3, 4] {
            let bricks = BrickGrid::new(ctx, &grey.texture, &grey.table, size).expect("grid");
            let grid = bricks.grid();
            let window =
                |b: u32, n: u32| (b * size).saturating_sub(1)..=((b + 1) * size).min(n - 1);
            let mut expected = Vec::new();
            for bz in 0..grid[2] {
                for by in 0..grid[1] {
                    for bx in 0..grid[0] {
                        let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                        for k in window(bz, dims[2]) {
                            for j in window(by, dims[1]) {
                                for i in window(bx, dims[0]) {
                                    let v = voxels[(i + dims[0] * (j + dims[1] * k)) as usize];
                                    lo = lo.min(v);
                                    hi = hi.max(v);
                                }
                            }
                        }
                        expected.push([lo, hi]);
                    }
                }
            }
            let gpu = bricks.min_max().expect("min-max");
            let wrong = (0..expected.len())
                .filter(|&n| gpu[n] != expected[n])
                .count();
            assert_eq!(
                wrong, 0,
                "{wrong} of grid {grid:?}'s ranges (bricks of {size}) differ from brute force"
            );
        }
    });
}

/// distance.comp's row sweeps give each brick's Chebyshev distance to the nearest brick of the
/// other kind, computed here by brute force: rows along every axis with and without a brick of
/// either kind, and an all-empty volume. A voxel at (1, 1, 1) in a brick of 4 lies in no other
/// brick's apron, so the visible bricks are the ones given one.
#[test]
fn brick_distances_match_brute_force_on_uneven_grids() {
    with_context(|ctx| {
        let grid = [9u32, 5, 21];
        let dims = grid.map(|g| g * DEFAULT_BRICK_SIZE);
        let index = |b: [u32; 3]| (b[0] + grid[0] * (b[1] + grid[1] * b[2])) as usize;
        let count = grid.iter().product::<u32>() as usize;
        let mut random = uniform_sequence(11);
        let mut sparse: Vec<bool> = (0..count).map(|_| random() < 0.15).collect();
        // A full row along x and one along z, beside rows of all empty bricks.
        for x in 0..grid[0] {
            sparse[index([x, 2, 7])] = true;
        }
        for z in 0..grid[2] {
            sparse[index([4, 0, z])] = true;
        }
        let edge = [
            [0.0, 1.0, 1.0, 1.0, 0.0],
            [0.5, 1.0, 1.0, 1.0, 0.0],
            [1.0, 1.0, 1.0, 1.0, 1.0],
        ];
        let tf = TransferFunction::from_rows(&edge, 1.0 / 256.0).expect("tf");
        for pattern in [sparse, vec![false; count]] {
            let mut voxels = vec![0u8; dims.iter().product::<u32>() as usize];
            for bz in 0..grid[2] {
                for by in 0..grid[1] {
                    for bx in 0..grid[0] {
                        if pattern[index([bx, by, bz])] {
                            let [i, j, k] = [bx, by, bz].map(|b| b * DEFAULT_BRICK_SIZE + 1);
                            voxels[(i + dims[0] * (j + dims[1] * k)) as usize] = 255;
                        }
                    }
                }
            }
            let volume = Volume::new(dims, [1.0; 3], VoxelData::U8(voxels))
                .and_then(|v| v.with_window([0.0, 255.0]))
                .expect("volume");
            let blocks = setup(ctx, volume, &tf);
            let bricks = BrickGrid::new(ctx, &blocks.texture, &blocks.table, DEFAULT_BRICK_SIZE)
                .expect("grid");
            assert_eq!(bricks.grid(), grid);
            assert_eq!(bricks.visible().expect("flags"), pattern);
            let coordinates = |n: usize| {
                let n = n as u32;
                [n % grid[0], n / grid[0] % grid[1], n / (grid[0] * grid[1])]
            };
            let expected: Vec<u32> = (0..count)
                .map(|n| {
                    let p = coordinates(n);
                    let nearest = (0..count)
                        .filter(|&m| pattern[m] != pattern[n])
                        .map(|m| {
                            let q = coordinates(m);
                            (0..3).map(|a| p[a].abs_diff(q[a])).max().unwrap_or(0)
                        })
                        .min()
                        .unwrap_or(65535);
                    if pattern[n] {
                        VISIBLE | nearest
                    } else {
                        nearest
                    }
                })
                .collect();
            let distances = bricks.distances().expect("distances");
            let wrong: Vec<usize> = (0..count)
                .filter(|&n| distances[n] != expected[n])
                .collect();
            assert!(
                wrong.is_empty(),
                "{} of {count} bricks' distances differ from brute force (first: brick {:?}, {} for {})",
                wrong.len(),
                wrong.first().map(|&n| coordinates(n)),
                wrong.first().map_or(0, |&n| distances[n]),
                wrong.first().map_or(0, |&n| expected[n])
            );
        }
    });
}

#[test]
fn jitter_is_reproducible_and_trades_banding_for_noise() {
    with_context(|ctx| {
        let tf = ml_tf();
        let ml = setup(
            ctx,
            generate(Synthetic::MarschnerLobb, [41, 41, 41]).expect("ml"),
            &tf,
        );
        let coarse = Cast::plain(Compositing::Under, 1.0 / 64.0);
        let expected = reference(&ml, &tf, &ortho(), coarse);
        let plain = cast(ctx, &ml, ortho(), coarse);
        let jittered = cast(
            ctx,
            &ml,
            ortho(),
            Cast {
                jitter: Some(7),
                ..coarse
            },
        );
        let again = cast(
            ctx,
            &ml,
            ortho(),
            Cast {
                jitter: Some(7),
                ..coarse
            },
        );
        let other = cast(
            ctx,
            &ml,
            ortho(),
            Cast {
                jitter: Some(8),
                ..coarse
            },
        );
        assert_eq!(
            jittered.pixels, again.pixels,
            "the same seed gives the same image"
        );
        assert_ne!(
            jittered.pixels, other.pixels,
            "another seed gives another pattern"
        );
        let loose = bounds(1.0, 1.0);
        let plain_error = measure(&plain, &expected, &loose);
        let jitter_error = measure(&jittered, &expected, &loose);
        println!("step 1/64 vs reference: no jitter {plain_error:?}, jitter {jitter_error:?}");
        // Jitter does not reduce the error's size, it breaks its structure: the RMSE stays of
        // the same order (within a factor of two either way).
        assert!(
            jitter_error.rmse < 2.0 * plain_error.rmse
                && plain_error.rmse < 2.0 * jitter_error.rmse
        );
    });
}

fn cast_multipass(
    ctx: &Context,
    setup: &Setup,
    camera: Camera,
    c: Cast,
    steps_per_pass: u32,
) -> FloatImage {
    let options = CastOptions {
        compositing: c.compositing,
        framebuffer: TargetFormat::Rgba32F,
        shading: c.shading,
        empty_space_skipping: false,
        classify: dvr::render::Classify::Post,
    };
    let target =
        RenderTarget::new(ctx, camera.width, camera.height, TargetFormat::Rgba32F).expect("target");
    let mut caster = MultipassRaycaster::new(
        ctx,
        (&setup.texture, &setup.table),
        options,
        &target.desc(),
        steps_per_pass,
    )
    .expect("multipass caster");
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        caster
            .prepare(
                0,
                &FrameSettings {
                    early_termination: c.termination,
                    ..FrameSettings::new(&camera, Sampling::Step(c.step))
                },
            )
            .expect("prepare")
    };
    // SAFETY: the textures outlive the call; the target matches the renderer.
    unsafe { render_frame(ctx, &caster, &target, BACKGROUND) }
        .expect("render")
        .image
}

#[test]
fn the_multipass_caster_matches_the_single_pass_caster() {
    with_context(|ctx| {
        let tf = sphere_tf();
        let sphere = setup(
            ctx,
            generate(Synthetic::Sphere, [48, 48, 48]).expect("sphere"),
            &tf,
        );
        let step = 1.0 / 256.0;
        for (label, cam, c) in [
            ("mp-persp", persp(), Cast::plain(Compositing::Under, step)),
            ("mp-inside", inside(), Cast::plain(Compositing::Under, step)),
            (
                "mp-ortho-xray",
                ortho(),
                Cast::plain(Compositing::XRay, step),
            ),
            (
                "mp-persp-terminated",
                persp(),
                Cast {
                    termination: 0.99,
                    ..Cast::plain(Compositing::Under, step)
                },
            ),
        ] {
            let single = cast(ctx, &sphere, cam, c);
            let multi = cast_multipass(ctx, &sphere, cam, c, 16);
            // Rays start at the rasterised front face rather than at the analytic entry, and
            // termination is checked between passes (every 16 steps) rather than per step.
            let bound = if c.termination < 1.0 {
                bounds(0.013, 3e-3)
            } else {
                bounds(5e-5, 5e-6)
            };
            assert_images_close(label, &multi, &single, &bound);
        }
        // And against the reference, shaded.
        let model = ShadingModel {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.2,
            shininess: 32.0,
            towards_light: None,
        };
        let c = Cast {
            shading: Some((model, Gradients::OnTheFly)),
            ..Cast::plain(Compositing::Under, step)
        };
        let multi = cast_multipass(ctx, &sphere, persp(), c, 64);
        let expected = reference(&sphere, &tf, &persp(), c);
        assert_images_close(
            "mp-shaded-reference",
            &multi,
            &expected,
            &bounds(2e-3, 2e-4),
        );
    });
}

/// A volume that changes over time, updated in a host's frame: the renderer's empty-space grid
/// and precomputed gradients follow the new voxels (`cmd_volume_changed`), so the image is the
/// reference's of the new volume, not a mix with the old one's skipped bricks and gradients.
#[test]
fn recorded_volume_updates_reach_skipping_and_gradients() {
    with_context(|ctx| {
        let n = 32u32;
        let ball = |centre: DVec3| -> Volume {
            let data = (0..n * n * n)
                .map(|index| {
                    let (i, j, k) = (index % n, (index / n) % n, index / (n * n));
                    let p = (DVec3::new(f64::from(i), f64::from(j), f64::from(k)) + 0.5)
                        / f64::from(n)
                        - 0.5;
                    (1.0 - (p - centre).length() / 0.3).max(0.0) as f32
                })
                .collect();
            Volume::new([n; 3], [1.0; 3], VoxelData::F32(data))
                .and_then(|v| v.with_window([0.0, 1.0]))
                .expect("volume")
        };
        let first = ball(DVec3::new(-0.2, 0.0, 0.0));
        let second = ball(DVec3::new(0.2, 0.1, 0.0));
        let tf = TransferFunction::from_rows(
            &[
                [0.0, 1.0, 1.0, 1.0, 0.0],
                [0.2, 1.0, 0.7, 0.3, 0.0],
                [1.0, 0.3, 0.6, 1.0, 0.1],
            ],
            1.0 / 256.0,
        )
        .expect("tf");
        let mut textures = setup(ctx, first, &tf);
        let model = ShadingModel {
            ambient: 0.3,
            diffuse: 0.6,
            specular: 0.3,
            shininess: 20.0,
            towards_light: None,
        };
        let options = CastOptions {
            compositing: Compositing::Under,
            framebuffer: TargetFormat::Rgba32F,
            shading: Some((model, Gradients::Precomputed)),
            empty_space_skipping: true,
            classify: dvr::render::Classify::Post,
        };
        let camera = look_at(
            [0.6, 0.4, 1.8],
            [0.0; 3],
            Projection::Perspective { fov_y: 35.0 },
            48,
        );
        let target = RenderTarget::new(ctx, 48, 48, TargetFormat::Rgba32F).expect("target");
        let mut caster = Raycaster::new(
            ctx,
            (&textures.texture, &textures.table),
            options,
            &target.desc(),
        )
        .expect("caster");
        let settings = FrameSettings::new(&camera, Sampling::Step(1.0 / 256.0));
        // SAFETY: every earlier frame of this renderer was submitted and waited for.
        unsafe { caster.prepare(0, &settings).expect("prepare") };
        // SAFETY: the textures outlive the call; the target matches the renderer.
        unsafe { render_frame(ctx, &caster, &target, BACKGROUND) }.expect("first frame");
        let mut staging = textures.texture.staging_ring(ctx, 1).expect("staging");
        ctx.submit_and_wait(|cmd| {
            // SAFETY: recording; the slot is free; everything outlives the wait.
            unsafe {
                textures.texture.cmd_update(cmd, &mut staging, 0, &second)?;
                caster.cmd_volume_changed(cmd);
            }
            Ok(())
        })
        .expect("recorded update");
        // SAFETY: every earlier frame of this renderer was submitted and waited for.
        unsafe { caster.prepare(0, &settings).expect("prepare") };
        // SAFETY: as above.
        let image = unsafe { render_frame(ctx, &caster, &target, BACKGROUND) }
            .expect("second frame")
            .image;
        textures.volume = second;
        let c = Cast {
            shading: Some((model, Gradients::Precomputed)),
            ..Cast::plain(Compositing::Under, 1.0 / 256.0)
        };
        let expected = reference(&textures, &tf, &camera, c);
        // The precomputed-gradient caster's bound on a smooth ball (rc-shaded-precomputed).
        assert_images_close("rc-volume-update", &image, &expected, &bounds(1e-3, 5e-5));
    });
}

/// The default termination threshold (the scene gives none) changes no channel by more than
/// half an 8-bit step against the same rays run to their end, on a scene where rays do stop:
/// both ray casters.
#[test]
fn the_default_termination_stays_within_half_an_eight_bit_step() {
    with_context(|ctx| {
        // Ten times the sphere scene's opacity: the core is opaque, so rays stop.
        let text = common::SPHERE_SCENE
            .replace("[1.0, 1,1,1, 0.3]", "[1.0, 1,1,1, 1.0]")
            .replace("0.05]", "0.5]");
        let mut scene = dvr::scene::Scene::parse(
            &text,
            std::path::Path::new("."),
            std::path::Path::new("t.toml"),
        )
        .expect("scene");
        let threshold = scene.render.early_termination;
        assert_eq!(threshold, 1.0 - 1.0 / 510.0);
        let volume = scene.load_volume().expect("volume");
        for method in [
            dvr::model::Method::Raycast,
            dvr::model::Method::RaycastMultipass,
        ] {
            scene.render.method = method;
            scene.render.early_termination = threshold;
            let stopped = dvr::headless::render_scene(Some(ctx), &scene, &volume)
                .expect("render")
                .image;
            scene.render.early_termination = 1.0;
            let full = dvr::headless::render_scene(Some(ctx), &scene, &volume)
                .expect("render")
                .image;
            // (1 - threshold) times the brightest behind (1 here), plus f32 accumulation.
            let bound = (1.0 - threshold) + 1e-5;
            let e = dvr::testing::compare(
                &stopped,
                &full,
                &dvr::testing::CompareBounds::uniform(bound),
            )
            .expect("compare");
            println!(
                "{method}: default termination against none: {}",
                e.summary()
            );
            assert_eq!(e.failing, 0, "{method}: {}", e.summary());
            assert!(e.max_abs > 0.0, "{method}: some rays must have stopped");
        }
    });
}

/// The step table (docs/MODEL.md §2) follows what a renderer is asked for: one caster rendering
/// steps A, B, A and then, after a table update alone, a new transfer function (and opacity
/// unit) gives, frame for frame, the image of a caster made for that frame alone, to the bit.
#[test]
fn the_step_table_follows_the_step_and_the_transfer_function() {
    with_context(|ctx| {
        let tf = ml_tf();
        let volume = generate(Synthetic::MarschnerLobb, [41, 41, 41]).expect("ml");
        let mut ml = setup(ctx, volume, &tf);
        let camera = persp();
        let options = CastOptions {
            compositing: Compositing::Under,
            framebuffer: TargetFormat::Rgba32F,
            shading: None,
            empty_space_skipping: false,
            classify: dvr::render::Classify::Post,
        };
        let target = RenderTarget::new(ctx, camera.width, camera.height, TargetFormat::Rgba32F)
            .expect("target");
        let mut caster =
            Raycaster::new(ctx, (&ml.texture, &ml.table), options, &target.desc()).expect("caster");
        let frame = |caster: &mut Raycaster, step: f64| {
            // SAFETY: every earlier frame of this renderer was submitted and waited for.
            unsafe {
                caster
                    .prepare(0, &FrameSettings::new(&camera, Sampling::Step(step)))
                    .expect("prepare")
            };
            // SAFETY: the textures outlive the call; the target matches the renderer.
            unsafe { render_frame(ctx, caster, &target, BACKGROUND) }
                .expect("render")
                .image
        };
        let exact = dvr::testing::CompareBounds::uniform(0.0);
        let (a, b) = (1.0 / 128.0, 1.0 / 96.0);
        for step in [a, b, a] {
            let reused = frame(&mut caster, step);
            let fresh = cast(ctx, &ml, camera, Cast::plain(Compositing::Under, step));
            let same = dvr::testing::compare(&reused, &fresh, &exact).expect("compare");
            assert!(same.within(&exact), "step {step}: {}", same.summary());
        }
        let changed = TransferFunction::from_rows(
            &[
                [0.0, 0.2, 0.4, 0.9, 0.0],
                [0.6, 0.9, 0.5, 0.1, 0.3],
                [1.0, 1.0, 1.0, 1.0, 0.05],
            ],
            1.0 / 128.0,
        )
        .expect("tf");
        // A post-classified caster without skipping needs no `transfer_changed` call
        // (docs/EMBEDDING.md): the step table follows the table's update by itself.
        ml.table.update(ctx, &changed).expect("update");
        let reused = frame(&mut caster, a);
        let fresh = cast(ctx, &ml, camera, Cast::plain(Compositing::Under, a));
        let same = dvr::testing::compare(&reused, &fresh, &exact).expect("compare");
        assert!(
            same.within(&exact),
            "new transfer function: {}",
            same.summary()
        );
        // An update to a table without opacity casts no ray (nothing to add), and one back
        // casts them again.
        let clear = TransferFunction::from_rows(
            &[[0.0, 1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0, 0.0]],
            1.0 / 128.0,
        )
        .expect("tf");
        ml.table.update(ctx, &clear).expect("update");
        let empty = frame(&mut caster, a);
        let background = empty.pixels[0];
        assert!(
            empty.pixels.iter().all(|p| *p == background),
            "{background:?}"
        );
        ml.table.update(ctx, &changed).expect("update");
        let again = frame(&mut caster, a);
        let same = dvr::testing::compare(&again, &fresh, &exact).expect("compare");
        assert!(
            same.within(&exact),
            "after the clear table: {}",
            same.summary()
        );
        assert_eq!(ctx.validation_errors(), 0);
    });
}

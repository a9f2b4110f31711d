//! View-aligned slicing against closed forms and the CPU reference.

mod common;

use common::{
    assert_close_to_reference, assert_images_close, ml_tf, setup, with_context, Bounds, Setup,
};
use dvr::camera::{intersect_box, Camera, Projection};
use dvr::headless::offscreen::render_frame;
use dvr::model::Compositing;
use dvr::model::Gradients;
use dvr::model::Sampling;
use dvr::model::ShadingModel;
use dvr::output::FloatImage;
use dvr::reference::{render_reference, ReferenceOptions};
use dvr::render::slicing::{Slice3d, SliceOptions};
use dvr::render::{FrameSettings, Renderer};
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::TransferFunction;
use dvr::volume::synthetic::{generate, Synthetic};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::Context;
use glam::DVec3;

fn render(
    ctx: &Context,
    setup: &Setup,
    camera: Camera,
    compositing: Compositing,
    spacing: Sampling,
    background: [f64; 3],
    format: TargetFormat,
) -> FloatImage {
    render_shaded(
        ctx,
        setup,
        camera,
        (compositing, spacing, background, format),
        None,
    )
}

fn render_shaded(
    ctx: &Context,
    setup: &Setup,
    camera: Camera,
    (compositing, spacing, background, format): (Compositing, Sampling, [f64; 3], TargetFormat),
    shading: Option<(ShadingModel, Gradients)>,
) -> FloatImage {
    let target = RenderTarget::new(ctx, camera.width, camera.height, format).expect("target");
    let mut slicer = Slice3d::new(
        ctx,
        (&setup.texture, &setup.table),
        SliceOptions {
            compositing,
            framebuffer: format,
            shading,
            classify: dvr::render::Classify::Post,
        },
        &target.desc(),
    )
    .expect("slicer");
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        slicer
            .prepare(0, &FrameSettings::new(&camera, spacing))
            .expect("prepare")
    };
    // SAFETY: the textures outlive the call; the target matches the renderer.
    unsafe { render_frame(ctx, &slicer, &target, background) }
        .expect("render")
        .image
}

fn uniform_volume(dims: [u32; 3]) -> Volume {
    let count = dims.iter().map(|&d| d as usize).product();
    Volume::new(dims, [1.0; 3], VoxelData::F32(vec![1.0; count]))
        .and_then(|v| v.with_window([0.0, 1.0]))
        .expect("volume")
}

fn camera(eye: [f64; 3], projection: Projection, size: u32) -> Camera {
    Camera {
        eye: DVec3::from(eye),
        target: DVec3::ZERO,
        up: DVec3::Y,
        projection,
        width: size,
        height: size,
    }
}

/// Per pixel, with L the pixel's own path length in the box and T = e^(-kappa L):
/// emission-absorption c (1 - T) + T bg; x-ray T bg; MIP/MinIP of the constant s,
/// a c + (1 - a) bg where the ray meets the box.
fn closed_form(
    camera: &Camera,
    half: DVec3,
    compositing: Compositing,
    (rgb, kappa, bg): ([f64; 3], f64, [f64; 3]),
) -> FloatImage {
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    for py in 0..camera.height {
        for px in 0..camera.width {
            let ray = camera.ray(px, py);
            let length = intersect_box(&ray, half).map_or(0.0, |(t0, t1)| t1 - t0);
            let transmittance = (-kappa * length).exp();
            // a of the constant sample, for MIP/MinIP: a = 1 - e^(-kappa * opacity_unit).
            let a = 1.0 - (-kappa / 256.0).exp();
            let pixel = std::array::from_fn(|c| {
                let value = match (compositing, c) {
                    (Compositing::Mip | Compositing::MinIp, _) if length <= 0.0 => {
                        if c == 3 {
                            0.0
                        } else {
                            bg[c]
                        }
                    }
                    (Compositing::Mip | Compositing::MinIp, 3) => a,
                    (Compositing::Mip | Compositing::MinIp, _) => a * rgb[c] + (1.0 - a) * bg[c],
                    (Compositing::XRay, 3) => 1.0 - transmittance,
                    (Compositing::XRay, _) => transmittance * bg[c],
                    (_, 3) => 1.0 - transmittance,
                    _ => rgb[c] * (1.0 - transmittance) + transmittance * bg[c],
                };
                value as f32
            });
            image.pixels[(py * camera.width + px) as usize] = pixel;
        }
    }
    image
}

/// Per-pixel check against the closed form. Where a ray's path in the box is at least one
/// slice spacing long (measured along the ray), some slice sample lies inside it and the
/// clipped segments sum to the exact length: the error bound is `interior` (fp32 and the
/// table). Shorter paths at the silhouette may hold no sample at all; there the bound is the
/// whole missing contribution `(1 - e^(-kappa L)) |c - bg|`.
fn check_closed_form(
    label: &str,
    image: &FloatImage,
    (camera, half, compositing): (&Camera, DVec3, Compositing),
    (rgb, kappa, bg): ([f64; 3], f64, [f64; 3]),
    step: f64,
    interior: f64,
) -> f64 {
    let expected = closed_form(camera, half, compositing, (rgb, kappa, bg));
    let forward = camera.frame().forward;
    let mut worst_interior = 0.0f64;
    let mut failures = Vec::new();
    for py in 0..camera.height {
        for px in 0..camera.width {
            let ray = camera.ray(px, py);
            let length = intersect_box(&ray, half).map_or(0.0, |(t0, t1)| t1 - t0);
            let spacing_on_ray = step / ray.direction.dot(forward);
            let index = (py * camera.width + px) as usize;
            let (got, want) = (image.pixels[index], expected.pixels[index]);
            let error = (0..4)
                .map(|c| (f64::from(got[c]) - f64::from(want[c])).abs())
                .fold(0.0, f64::max);
            // A path shorter than the spacing may hold no sample: it then shows the background.
            let bound = if length >= spacing_on_ray {
                worst_interior = worst_interior.max(error);
                interior
            } else {
                let missing = match compositing {
                    Compositing::Mip | Compositing::MinIp => 1.0,
                    _ => 1.0 - (-kappa * length).exp(),
                };
                missing + interior
            };
            if error > bound {
                failures.push((
                    px,
                    py,
                    error,
                    bound,
                    got[3],
                    want[3],
                    length,
                    spacing_on_ray,
                ));
            }
        }
    }
    if !failures.is_empty() {
        eprintln!(
            "{label}: {} pixels over their bound, e.g. {:?}",
            failures.len(),
            &failures[..failures.len().min(8)]
        );
        assert_images_close(
            label,
            image,
            &expected,
            &Bounds {
                threshold: interior,
                max_failing_pixels: 0,
                rmse: 0.0,
                alpha: true,
            },
        );
        panic!(
            "{label}: {} pixels over their bound, e.g. {:?}",
            failures.len(),
            &failures[..failures.len().min(5)]
        );
    }
    worst_interior
}

const RGB: [f64; 3] = [0.9, 0.6, 0.3];
const BACKGROUND: [f64; 3] = [0.1, 0.2, 0.3];

fn constant_tf(a: f64) -> TransferFunction {
    TransferFunction::from_rows(
        &[
            [0.0, RGB[0], RGB[1], RGB[2], a],
            [1.0, RGB[0], RGB[1], RGB[2], a],
        ],
        1.0 / 256.0,
    )
    .expect("tf")
}

fn look(eye: [f64; 3], target: [f64; 3], projection: Projection) -> Camera {
    Camera {
        target: DVec3::from(target),
        ..camera(eye, projection, 64)
    }
}

/// Renders each case and checks it against the closed form; returns the worst interior error.
fn closed_form_cases(
    ctx: &Context,
    cases: &[(&str, Camera)],
    steps: &[f64],
    modes: &[Compositing],
    format: TargetFormat,
    interior: f64,
) -> f64 {
    let tf = constant_tf(0.02);
    let kappa = tf.extinction(1.0);
    let setup = setup(ctx, uniform_volume([8, 6, 5]), &tf);
    let half = setup.volume.half_extent();
    let mut worst = 0.0f64;
    for (name, cam) in cases {
        for &step in steps {
            for &compositing in modes {
                let image = render(
                    ctx,
                    &setup,
                    *cam,
                    compositing,
                    Sampling::Step(step),
                    BACKGROUND,
                    format,
                );
                let label = format!(
                    "closed-form-{name}-{}-{}-{}",
                    compositing.name(),
                    format.name(),
                    (1.0 / step).round()
                );
                let error = check_closed_form(
                    &label,
                    &image,
                    (cam, half, compositing),
                    (RGB, kappa, BACKGROUND),
                    step,
                    interior,
                );
                println!("{label}: max error {error:.2e} where the path holds a slice");
                worst = worst.max(error);
            }
        }
    }
    worst
}

#[test]
fn uniform_volume_matches_the_closed_form() {
    with_context(|ctx| {
        let cases = [
            (
                "ortho",
                camera(
                    [1.3, 0.9, 2.0],
                    Projection::Orthographic { height: 1.4 },
                    64,
                ),
            ),
            (
                "persp",
                camera(
                    [1.1, -0.8, 1.9],
                    Projection::Perspective { fov_y: 40.0 },
                    64,
                ),
            ),
        ];
        let modes = [
            Compositing::Under,
            Compositing::Over,
            Compositing::XRay,
            Compositing::Mip,
            Compositing::MinIp,
        ];
        closed_form_cases(
            ctx,
            &cases,
            &[1.0 / 64.0, 1.0 / 256.0, 1.0 / 1000.0],
            &modes,
            TargetFormat::Rgba32F,
            1e-3,
        );
    });
}

#[test]
fn axis_diagonal_grazing_and_inside_views_match_the_closed_form() {
    with_context(|ctx| {
        let ortho = Projection::Orthographic { height: 1.3 };
        let persp = Projection::Perspective { fov_y: 50.0 };
        let cases = [
            ("axis-z", look([0.0, 0.0, 2.0], [0.0; 3], ortho)),
            ("axis-x-persp", look([2.5, 0.0, 0.0], [0.0; 3], persp)),
            ("diagonal", look([1.5, 1.5, 1.5], [0.0; 3], persp)),
            // Rays along the top face y = h_y (0.375) and through the front-top edge.
            ("grazing", look([2.0, 0.375, 0.0], [0.0, 0.375, 0.0], ortho)),
            (
                "grazing-edge",
                look([2.0, 0.375, 0.3125], [0.0, 0.375, 0.3125], persp),
            ),
            (
                "inside-persp",
                look(
                    [0.1, 0.05, 0.2],
                    [-1.0, -0.3, -0.4],
                    Projection::Perspective { fov_y: 70.0 },
                ),
            ),
            (
                "inside-ortho",
                look([0.2, -0.1, 0.1], [0.0, 0.0, -1.0], ortho),
            ),
        ];
        let modes = [Compositing::Under, Compositing::Over, Compositing::Mip];
        closed_form_cases(
            ctx,
            &cases,
            &[1.0 / 128.0],
            &modes,
            TargetFormat::Rgba32F,
            1e-3,
        );
    });
}

#[test]
fn lower_precision_framebuffers_stay_within_their_rounding() {
    with_context(|ctx| {
        let cases = [(
            "persp",
            camera(
                [1.1, -0.8, 1.9],
                Projection::Perspective { fov_y: 40.0 },
                64,
            ),
        )];
        let modes = [Compositing::Under, Compositing::Over];
        // Each blend rounds to the format: fp16 keeps 11 bits (2^-11 ~ 4.9e-4 relative per
        // slice), UNORM8 half a step (2e-3 absolute per slice); ~100 slices accumulate it.
        let half = closed_form_cases(
            ctx,
            &cases,
            &[1.0 / 64.0],
            &modes,
            TargetFormat::Rgba16F,
            1e-2,
        );
        let eight = closed_form_cases(ctx, &cases, &[1.0 / 64.0], &modes, TargetFormat::Rgba8, 0.1);
        println!("rgba16f worst {half:.2e}, rgba8 worst {eight:.2e}");
    });
}

fn reference_case(
    ctx: &Context,
    name: &str,
    (volume, tf): (Volume, &TransferFunction),
    (cam, compositing, step): (Camera, Compositing, f64),
    bounds: Bounds,
) -> common::ImageError {
    let setup = setup(ctx, volume, tf);
    let image = render(
        ctx,
        &setup,
        cam,
        compositing,
        Sampling::Step(step),
        BACKGROUND,
        TargetFormat::Rgba32F,
    );
    let options = ReferenceOptions {
        step: step.min(1.0 / 1024.0),
        background: BACKGROUND,
        shading: None,
        shadow: None,
        opaque: Vec::new(),
        weight_precision: None,
        table_size: None,
        precomputed_gradients: false,
        pre_classified: None,
        end_shift: 0.0,
        step_axis: None,
        phase: 0.0,
    };
    let expected =
        render_reference(&setup.volume, tf, &cam, compositing, &options).expect("reference");
    assert_close_to_reference(
        ctx,
        name,
        (&image, &expected),
        (&setup.volume, tf, &cam, compositing),
        (&options, false),
        &bounds,
    )
}

fn sphere_tf() -> TransferFunction {
    TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.2, 0.2, 0.4, 1.0, 0.01],
            [0.6, 1.0, 0.7, 0.2, 0.05],
            [1.0, 1.0, 1.0, 1.0, 0.3],
        ],
        1.0 / 256.0,
    )
    .expect("tf")
}

#[test]
fn sphere_and_marschner_lobb_match_the_reference() {
    with_context(|ctx| {
        let persp = camera([1.2, 0.7, 1.8], Projection::Perspective { fov_y: 35.0 }, 96);
        let ortho = camera(
            [-1.0, 1.4, 1.5],
            Projection::Orthographic { height: 1.3 },
            96,
        );
        // Bounds are about three times what was measured on lavapipe (closing note of issue 3).
        let sphere = || generate(Synthetic::Sphere, [48, 48, 48]).expect("sphere");
        let ml = || generate(Synthetic::MarschnerLobb, [41, 41, 41]).expect("ml");
        let bounds = |threshold: f64, rmse: f64| Bounds {
            threshold,
            max_failing_pixels: 0,
            rmse,
            alpha: true,
        };
        for (name, volume, tf, cam, compositing, step, b) in [
            (
                "ref-sphere-persp-under",
                sphere(),
                sphere_tf(),
                persp,
                Compositing::Under,
                1.0 / 256.0,
                bounds(2e-4, 2e-5),
            ),
            (
                "ref-sphere-ortho-over",
                sphere(),
                sphere_tf(),
                ortho,
                Compositing::Over,
                1.0 / 256.0,
                bounds(2e-4, 2e-5),
            ),
            (
                "ref-sphere-persp-mip",
                sphere(),
                sphere_tf(),
                persp,
                Compositing::Mip,
                1.0 / 256.0,
                bounds(2e-3, 5e-5),
            ),
            (
                "ref-sphere-ortho-xray",
                sphere(),
                sphere_tf(),
                ortho,
                Compositing::XRay,
                1.0 / 256.0,
                bounds(2e-4, 1e-5),
            ),
            (
                "ref-ml-persp-under",
                ml(),
                ml_tf(),
                persp,
                Compositing::Under,
                1.0 / 256.0,
                bounds(0.035, 3e-3),
            ),
            (
                "ref-ml-ortho-under",
                ml(),
                ml_tf(),
                ortho,
                Compositing::Under,
                1.0 / 512.0,
                bounds(0.01, 1e-3),
            ),
            (
                "ref-ml-ortho-minip",
                ml(),
                ml_tf(),
                ortho,
                Compositing::MinIp,
                1.0 / 256.0,
                bounds(0.06, 4e-3),
            ),
        ] {
            reference_case(ctx, name, (volume, &tf), (cam, compositing, step), b);
        }
    });
}

#[test]
fn over_equals_under_and_halving_the_step_changes_little() {
    with_context(|ctx| {
        let setup = setup(
            ctx,
            generate(Synthetic::MarschnerLobb, [41, 41, 41]).expect("ml"),
            &ml_tf(),
        );
        let cam = camera([1.2, 0.7, 1.8], Projection::Perspective { fov_y: 35.0 }, 96);
        let at = |compositing, step| {
            render(
                ctx,
                &setup,
                cam,
                compositing,
                Sampling::Step(step),
                BACKGROUND,
                TargetFormat::Rgba32F,
            )
        };
        let under = at(Compositing::Under, 1.0 / 256.0);
        let over = at(Compositing::Over, 1.0 / 256.0);
        // Only the order of fp32 additions differs.
        assert_images_close(
            "over-vs-under",
            &over,
            &under,
            &Bounds {
                threshold: 1e-4,
                max_failing_pixels: 0,
                rmse: 1e-5,
                alpha: true,
            },
        );
        // Opacity correction makes the image independent of the sampling distance up to the
        // quadrature error, which shrinks with the step: 1/256 -> 1/512 moves the image less
        // than 1/128 -> 1/256 does.
        let fine = at(Compositing::Under, 1.0 / 512.0);
        let coarse = at(Compositing::Under, 1.0 / 128.0);
        let close = assert_images_close(
            "halving-step",
            &fine,
            &under,
            &Bounds {
                threshold: 0.03,
                max_failing_pixels: 0,
                rmse: 5e-3,
                alpha: true,
            },
        );
        let far = common::measure(
            &coarse,
            &under,
            &Bounds {
                threshold: 0.03,
                max_failing_pixels: 0,
                rmse: 0.0,
                alpha: true,
            },
        );
        println!("step 1/256 vs 1/512: {close:?}; 1/128 vs 1/256: {far:?}");
        assert!(
            close.rmse < far.rmse,
            "a finer step must move the image less"
        );
    });
}

#[test]
fn shaded_slicing_matches_the_reference() {
    with_context(|ctx| {
        let tf = sphere_tf();
        let setup = setup(
            ctx,
            generate(Synthetic::Sphere, [48, 48, 48]).expect("sphere"),
            &tf,
        );
        let cam = camera([1.2, 0.7, 1.8], Projection::Perspective { fov_y: 35.0 }, 96);
        let model = ShadingModel {
            ambient: 0.3,
            diffuse: 0.7,
            specular: 0.2,
            shininess: 32.0,
            towards_light: Some(DVec3::new(0.3, 1.0, 0.5).normalize()),
        };
        let step = 1.0 / 256.0;
        let options = ReferenceOptions {
            step: 1.0 / 1024.0,
            background: BACKGROUND,
            shading: Some(model),
            shadow: None,
            opaque: Vec::new(),
            weight_precision: None,
            table_size: None,
            precomputed_gradients: false,
            pre_classified: None,
            end_shift: 0.0,
            step_axis: None,
            phase: 0.0,
        };
        let expected = render_reference(&setup.volume, &tf, &cam, Compositing::Under, &options)
            .expect("reference");
        for (label, gradients, b) in [
            ("slice-shaded-fly", Gradients::OnTheFly, (2e-4, 2e-5)),
            (
                "slice-shaded-precomputed",
                Gradients::Precomputed,
                (2e-4, 2e-5),
            ),
        ] {
            let image = render_shaded(
                ctx,
                &setup,
                cam,
                (
                    Compositing::Under,
                    Sampling::Step(step),
                    BACKGROUND,
                    TargetFormat::Rgba32F,
                ),
                Some((model, gradients)),
            );
            assert_close_to_reference(
                ctx,
                label,
                (&image, &expected),
                (&setup.volume, &tf, &cam, Compositing::Under),
                (&options, gradients == Gradients::Precomputed),
                &Bounds {
                    threshold: b.0,
                    max_failing_pixels: 0,
                    rmse: b.1,
                    alpha: true,
                },
            );
        }
    });
}

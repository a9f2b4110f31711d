//! Half-angle slicing against the CPU reference with docs/MODEL.md §6 shadows: a dense ball over a
//! faint slab lit from above (the ball's shadow on the slab), the light behind the volume as
//! seen from the eye (back-to-front order), and the light along the view direction.

mod common;

use ash::vk;
use common::{assert_images_close, with_context, Bounds, ImageError};
use dvr::camera::{Camera, Projection};
use dvr::headless::offscreen::render_frame;
use dvr::model::Compositing;
use dvr::model::Gradients;
use dvr::model::Sampling;
use dvr::model::{ShadingModel, ShadowLight};
use dvr::output::FloatImage;
use dvr::reference::{render_reference, ReferenceOptions};
use dvr::render::slicing::{half_angle, EyeOrder, HalfAngle};
use dvr::render::{FrameSettings, Renderer};
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::transfer::TransferFunction;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::Context;
use glam::DVec3;

const BACKGROUND: [f64; 3] = [0.05, 0.05, 0.1];
const SIZE: u32 = 64;

/// s = 1 in a ball above the centre (two-voxel smooth edge), 0.5 in a slab below, else 0.
fn ball_over_slab(n: u32) -> Volume {
    let mut data = Vec::with_capacity((n * n * n) as usize);
    let voxel = 1.0 / f64::from(n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let p = DVec3::new(i as f64, j as f64, k as f64) * voxel
                    + DVec3::splat(0.5 * voxel)
                    - 0.5;
                let ball = ((0.18 - (p - DVec3::new(0.0, 0.12, 0.0)).length()) / (2.0 * voxel)
                    + 0.5)
                    .clamp(0.0, 1.0);
                let slab = if (-0.32..=-0.22).contains(&p.y) {
                    0.5
                } else {
                    0.0
                };
                data.push(ball.max(slab) as f32);
            }
        }
    }
    Volume::new([n; 3], [1.0; 3], VoxelData::F32(data))
        .and_then(|v| v.with_window([0.0, 1.0]))
        .expect("volume")
}

fn tf() -> TransferFunction {
    TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.35, 0.9, 0.9, 0.9, 0.0],
            [0.45, 0.9, 0.9, 0.9, 0.02],
            [0.55, 0.9, 0.9, 0.9, 0.02],
            [0.65, 1.0, 0.6, 0.3, 0.0],
            [0.85, 1.0, 0.6, 0.3, 0.35],
            [1.0, 1.0, 0.6, 0.3, 0.35],
        ],
        1.0 / 256.0,
    )
    .expect("tf")
}

fn camera(eye: [f64; 3]) -> Camera {
    Camera {
        eye: DVec3::from(eye),
        target: DVec3::ZERO,
        up: DVec3::Y,
        projection: Projection::Perspective { fov_y: 38.0 },
        width: SIZE,
        height: SIZE,
    }
}

struct Case {
    light: ShadowLight,
    camera: Camera,
    shading: Option<ShadingModel>,
    light_extent: u32,
}

fn render(
    ctx: &Context,
    volume: &Volume,
    tf: &TransferFunction,
    case: &Case,
    step: f64,
) -> (FloatImage, EyeOrder) {
    let texture = VolumeTexture::upload(ctx, volume, UploadOptions::default()).expect("upload");
    let table = TransferTexture::new(ctx, tf, table_size_for(ctx)).expect("table");
    let extent = vk::Extent2D {
        width: case.light_extent,
        height: case.light_extent,
    };
    let shading = case.shading.map(|m| (m, Gradients::OnTheFly));
    let target = RenderTarget::new(ctx, SIZE, SIZE, TargetFormat::Rgba32F).expect("target");
    let mut slicer = HalfAngle::new(
        ctx,
        (&texture, &table),
        TargetFormat::Rgba32F,
        &target.desc(),
        shading,
        (case.light, extent),
        dvr::render::Classify::Post,
    )
    .expect("halfangle");
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        slicer
            .prepare(0, &FrameSettings::new(&case.camera, Sampling::Step(step)))
            .expect("prepare")
    };
    let plan = slicer.plan(0).expect("planned");
    (
        // SAFETY: the textures outlive the call; the target matches the renderer.
        unsafe { render_frame(ctx, &slicer, &target, BACKGROUND) }
            .expect("render")
            .image,
        plan.order,
    )
}

fn reference(volume: &Volume, tf: &TransferFunction, case: &Case) -> FloatImage {
    let options = ReferenceOptions {
        step: 1.0 / 512.0,
        background: BACKGROUND,
        shading: case.shading,
        shadow: Some(case.light),
        opaque: Vec::new(),
        weight_precision: None,
        table_size: None,
        precomputed_gradients: false,
        pre_classified: None,
        end_shift: 0.0,
        step_axis: None,
        phase: 0.0,
    };
    render_reference(volume, tf, &case.camera, Compositing::Under, &options).expect("reference")
}

fn light(dir: [f64; 3]) -> ShadowLight {
    ShadowLight {
        light_dir: DVec3::from(dir).normalize(),
        color: DVec3::new(1.0, 0.95, 0.9),
        ambient: 0.2,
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
fn half_angle_shadows_match_the_reference() {
    with_context(|ctx| {
        let volume = ball_over_slab(40);
        let tf = tf();
        let eye = [0.35, 0.55, 2.2];
        let view = (-DVec3::from(eye)).normalize();
        let cases = [
            (
                "ha-light-above",
                Case {
                    light: light([0.0, -1.0, 0.0]),
                    camera: camera(eye),
                    shading: None,
                    light_extent: 256,
                },
                EyeOrder::Under,
            ),
            (
                "ha-light-behind",
                Case {
                    light: light([0.1, -0.4, 1.0]),
                    camera: camera(eye),
                    shading: None,
                    light_extent: 256,
                },
                EyeOrder::Over,
            ),
            (
                "ha-ortho-light-side",
                Case {
                    light: light([1.0, -0.3, 0.0]),
                    camera: Camera {
                        projection: Projection::Orthographic { height: 1.2 },
                        ..camera(eye)
                    },
                    shading: None,
                    light_extent: 256,
                },
                EyeOrder::Over,
            ),
            (
                "ha-light-along-view",
                Case {
                    light: ShadowLight {
                        light_dir: view,
                        ..light([0.0, -1.0, 0.0])
                    },
                    camera: camera(eye),
                    shading: None,
                    light_extent: 256,
                },
                EyeOrder::Under,
            ),
            (
                "ha-shaded",
                Case {
                    light: light([0.3, -1.0, -0.2]),
                    camera: camera(eye),
                    shading: Some(ShadingModel {
                        ambient: 0.3,
                        diffuse: 0.7,
                        specular: 0.2,
                        shininess: 16.0,
                        towards_light: None,
                    }),
                    light_extent: 256,
                },
                EyeOrder::Under,
            ),
        ];
        for (label, case, order) in cases {
            let (image, got_order) = render(ctx, &volume, &tf, &case, 1.0 / 256.0);
            assert_eq!(got_order, order, "{label}: the eye's compositing order");
            let expected = reference(&volume, &tf, &case);
            // Measured on lavapipe: RMSE 0.8-1.8e-3, max 0.023-0.063 (at the ball's silhouette
            // and its shadow's edge, where the light buffer's bilinear lookup blurs).
            let error = assert_images_close(label, &image, &expected, &bounds(0.12, 5e-3));
            println!("{label}: {error:?}");
        }
    });
}

/// The pixel where box-space point `p` appears.
fn pixel_of(camera: &Camera, p: DVec3) -> (u32, u32) {
    let clip = dvr::view::View::of_camera(camera, 10.0).clip_from_box() * p.extend(1.0);
    let ndc = clip.truncate() / clip.w;
    let x = ((ndc.x + 1.0) * 0.5 * f64::from(camera.width)) as u32;
    let y = ((ndc.y + 1.0) * 0.5 * f64::from(camera.height)) as u32;
    (x.min(camera.width - 1), y.min(camera.height - 1))
}

#[test]
fn the_shadow_is_there_and_the_light_buffer_resolution_matters_little() {
    with_context(|ctx| {
        let volume = ball_over_slab(40);
        let tf = tf();
        let above = |extent| Case {
            light: light([0.0, -1.0, 0.0]),
            camera: camera([0.0, 0.9, 2.0]),
            shading: None,
            light_extent: extent,
        };
        let expected = reference(&volume, &tf, &above(SIZE));
        // On the slab's top, straight under the ball (in its shadow) and off to the side (lit).
        let cam = above(SIZE).camera;
        let shadowed = pixel_of(&cam, DVec3::new(0.0, -0.22, 0.1));
        let lit = pixel_of(&cam, DVec3::new(0.36, -0.22, 0.1));
        let brightness = |image: &FloatImage, (x, y): (u32, u32)| {
            let p = image.get(x, y);
            f64::from(p[0] + p[1] + p[2])
        };
        let mut errors: Vec<ImageError> = Vec::new();
        for extent in [16, 64, 256] {
            let (image, _) = render(ctx, &volume, &tf, &above(extent), 1.0 / 256.0);
            let e = common::measure(&image, &expected, &bounds(1.0, 1.0));
            let ratio = brightness(&image, shadowed) / brightness(&image, lit);
            println!("light buffer {extent}^2: {e:?}, shadowed / lit slab {ratio:.3}");
            assert!(
                ratio < 0.8,
                "{extent}^2: the ball must shadow the slab (ratio {ratio})"
            );
            errors.push(e);
        }
        let reference_ratio = brightness(&expected, shadowed) / brightness(&expected, lit);
        println!("reference: shadowed / lit slab {reference_ratio:.3}");
        assert!(reference_ratio < 0.8, "the reference shadows the slab too");
        // A finer light buffer brings the image closer to the reference.
        assert!(
            errors[1].rmse < errors[0].rmse,
            "64^2 beats 16^2: {errors:?}"
        );
        assert!(
            errors[2].rmse < errors[1].rmse,
            "256^2 beats 64^2: {errors:?}"
        );
        let (_, order) = half_angle(DVec3::NEG_Z, DVec3::NEG_Y);
        assert_eq!(order, EyeOrder::Under);
        let (_, order) = half_angle(DVec3::NEG_Z, DVec3::Z);
        assert_eq!(order, EyeOrder::Over);
    });
}

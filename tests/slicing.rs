//! View-aligned slicing against closed forms and the CPU reference.

mod common;

use common::{assert_images_close, output_dir, with_context, Bounds};
use dvr::camera::{intersect_box, Camera, Projection};
use dvr::output::FloatImage;
use dvr::reference::Compositing;
use dvr::render::offscreen::render_slices;
use dvr::render::slice3d::{FrameSettings, Slice3d, SliceSpacing};
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::texture::{TransferTexture, DEFAULT_TABLE_SIZE};
use dvr::transfer::TransferFunction;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::Context;
use glam::DVec3;

struct Setup {
    volume: Volume,
    texture: VolumeTexture,
    table: TransferTexture,
}

fn setup(ctx: &Context, volume: Volume, tf: &TransferFunction) -> Setup {
    let texture = VolumeTexture::upload(ctx, &volume, UploadOptions::default()).expect("upload");
    let table = TransferTexture::new(ctx, tf, DEFAULT_TABLE_SIZE).expect("table");
    Setup {
        volume,
        texture,
        table,
    }
}

fn render(
    ctx: &Context,
    setup: &Setup,
    camera: Camera,
    compositing: Compositing,
    spacing: SliceSpacing,
    background: [f64; 3],
    format: TargetFormat,
) -> FloatImage {
    let extent = ash::vk::Extent2D {
        width: camera.width,
        height: camera.height,
    };
    let mut slicer = Slice3d::new(
        ctx,
        &setup.texture,
        &setup.table,
        setup.volume.half_extent(),
        compositing,
        format,
        extent,
    )
    .expect("slicer");
    let target = RenderTarget::new(ctx, camera.width, camera.height, format).expect("target");
    let settings = FrameSettings {
        camera,
        spacing,
        background,
    };
    render_slices(ctx, &mut slicer, &target, &settings)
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

/// c (1 - e^(-kappa L)) + e^(-kappa L) bg per pixel, L the pixel's own path length in the box.
fn closed_form(camera: &Camera, half: DVec3, rgb: [f64; 3], kappa: f64, bg: [f64; 3]) -> FloatImage {
    let mut image = FloatImage::filled(camera.width, camera.height, [0.0; 4]);
    for py in 0..camera.height {
        for px in 0..camera.width {
            let ray = camera.ray(px, py);
            let length = intersect_box(&ray, half).map_or(0.0, |(t0, t1)| t1 - t0);
            let transmittance = (-kappa * length).exp();
            let pixel = std::array::from_fn(|c| {
                if c == 3 {
                    (1.0 - transmittance) as f32
                } else {
                    (rgb[c] * (1.0 - transmittance) + transmittance * bg[c]) as f32
                }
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
    camera: &Camera,
    half: DVec3,
    (rgb, kappa, bg): ([f64; 3], f64, [f64; 3]),
    step: f64,
    interior: f64,
) -> f64 {
    let expected = closed_form(camera, half, rgb, kappa, bg);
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
            let bound = if length >= spacing_on_ray {
                worst_interior = worst_interior.max(error);
                interior
            } else {
                let contrast = (0..3).map(|c| (rgb[c] - bg[c]).abs()).fold(1.0f64, f64::max);
                (1.0 - (-kappa * length).exp()) * contrast + interior
            };
            if error > bound {
                failures.push((px, py, error, bound, got[3], want[3], length, spacing_on_ray));
            }
        }
    }
    if !failures.is_empty() {
        eprintln!("{label}: {} pixels over their bound, e.g. {:?}", failures.len(), &failures[..failures.len().min(8)]);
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
        panic!("{label}: {} pixels over their bound, e.g. {:?}", failures.len(), &failures[..failures.len().min(5)]);
    }
    worst_interior
}

#[test]
fn uniform_volume_matches_the_closed_form() {
    with_context(|ctx| {
        let rgb = [0.9, 0.6, 0.3];
        let a = 0.02;
        let tf = TransferFunction::from_rows(
            &[[0.0, rgb[0], rgb[1], rgb[2], a], [1.0, rgb[0], rgb[1], rgb[2], a]],
            1.0 / 256.0,
        )
        .expect("tf");
        let kappa = tf.extinction(1.0);
        let setup = setup(ctx, uniform_volume([8, 6, 5]), &tf);
        let half = setup.volume.half_extent();
        let bg = [0.1, 0.2, 0.3];
        let cameras = [
            ("ortho", camera([1.3, 0.9, 2.0], Projection::Orthographic { height: 1.4 }, 64)),
            ("persp", camera([1.1, -0.8, 1.9], Projection::Perspective { fov_y: 40.0 }, 64)),
        ];
        for (name, cam) in cameras {
            for step in [1.0 / 64.0, 1.0 / 256.0, 1.0 / 1000.0] {
                for compositing in [Compositing::Under, Compositing::Over] {
                    let image = render(ctx, &setup, cam, compositing, SliceSpacing::Step(step), bg, TargetFormat::Rgba32F);
                    let label = format!("closed-form-{name}-{}-{}", compositing.name(), (1.0 / step).round());
                    let worst = check_closed_form(&label, &image, &cam, half, (rgb, kappa, bg), step, 1e-3);
                    println!("{label}: max error {worst:.2e} where the path holds a slice");
                }
            }
        }
    });
}

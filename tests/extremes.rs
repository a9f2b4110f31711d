//! Numerical extremes (issue 16), each found from outside and failing before its fix: f32
//! volumes far from zero or at the ends of f32's range render as the reference does (they were
//! blank or off by 0.65); spacings at the ends of f64 keep the box finite (the reference
//! looped forever on a NaN box); settings whose f32 image overflows (an eye at 1e200, a fov of
//! 1e-5°, an opacity unit of 1e-40, a specular of 1e300, a window of ±1e308) are refused in one
//! line that names the key, and the largest accepted values render finite pixels.

mod common;
mod volume_files;

use std::path::Path;

use common::{output_dir, with_context};
use dvr::scene::Scene;
use dvr::testing::{check_against_reference, check_images, CompareBounds, FailBudget};
use dvr::volume::{Volume, VoxelData};
use dvr::Error;

const SIDE: u32 = 16;

fn scene(method: &str, extra: &str) -> Scene {
    let render = format!("method = \"{method}\"\nstep = 0.02\nframebuffer = \"rgba32f\"\n{extra}");
    common::sphere_scene(SIDE, [24, 24], &render, "")
}

/// A voxel value of the normalised radius.
type Profile = fn(f64) -> f64;

/// A radial ramp `f(s)`, `s = 1 - r` clamped at 0, as f32 voxels.
fn ramp(f: impl Fn(f64) -> f64) -> Vec<f32> {
    let n = SIDE as usize;
    let mut values = Vec::with_capacity(n * n * n);
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let c = |x: usize| (x as f64 + 0.5) / n as f64 * 2.0 - 1.0;
                let r = (c(i).powi(2) + c(j).powi(2) + c(k).powi(2)).sqrt();
                values.push(f((1.0 - r).max(0.0)) as f32);
            }
        }
    }
    values
}

/// Each volume renders as its unscaled self does (its voxels mapped through its window in
/// f64: the same scalars), with every GPU method, to f32 rounding (1e-4 on every channel);
/// the unscaled ramp renders as the reference does.
#[test]
fn f32_volumes_far_from_zero_or_at_the_ends_of_f32_render_as_their_unscaled_selves() {
    let cases: [(&str, Profile); 4] = [
        ("offset 1e6", |s| 1e6 + s),
        ("offset -3e5", |s| -3e5 + 16.0 * s),
        ("magnitude 1e-38", |s| 1e-38 * s),
        ("magnitude 1e38", |s| 1e38 * s),
    ];
    let volume = |values: Vec<f32>| {
        Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(values)).expect("volume")
    };
    with_context(|ctx| {
        checked(ctx, &scene("raycast", ""), &volume(ramp(|s| s)), "unscaled");
        for (name, f) in cases {
            let extreme = volume(ramp(f));
            let [lo, hi] = extreme.window();
            let VoxelData::F32(values) = extreme.data() else {
                unreachable!()
            };
            let unscaled = volume(
                values
                    .iter()
                    .map(|&v| ((f64::from(v) - lo) / (hi - lo)) as f32)
                    .collect(),
            );
            for method in ["slice3d", "slice2d", "raycast", "raycast-multipass"] {
                let scene = scene(method, "");
                let label = format!("{name} {method}").replace(' ', "-");
                let render = |v: &Volume| {
                    dvr::headless::render_scene(Some(ctx), &scene, v)
                        .unwrap_or_else(|e| panic!("{label}: {e}"))
                        .image
                };
                let bounds = CompareBounds {
                    threshold: [1e-4; 4],
                    failing: FailBudget::Count(0),
                    rmse: None,
                    alpha: true,
                };
                let comparison = check_images(
                    &label,
                    &render(&extreme),
                    &render(&unscaled),
                    &bounds,
                    &output_dir(),
                )
                .unwrap_or_else(|e| panic!("{label}: {e}"));
                println!("{label}: {}", comparison.summary());
            }
        }
    });
}

#[test]
fn spacings_at_the_ends_of_f64_keep_the_box_finite() {
    let data = || VoxelData::F32(ramp(|s| s));
    let unit = Volume::new([SIDE; 3], [1.0; 3], data()).expect("volume");
    for spacing in [[1e308; 3], [1e-300; 3], [1e308, 1e308, 5e307]] {
        let volume = Volume::new([SIDE; 3], spacing, data()).expect("volume");
        let half = volume.half_extent();
        assert!(
            half.is_finite() && half.min_element() > 0.0,
            "{spacing:?}: {half}"
        );
        if spacing[0] == spacing[2] {
            assert!((half - unit.half_extent()).abs().max_element() < 1e-15);
        }
    }
    with_context(|ctx| {
        let volume = Volume::new([SIDE; 3], [1e308; 3], data()).expect("volume");
        checked(ctx, &scene("raycast", ""), &volume, "spacing-1e308");
    });
}

/// Each case: a scene snippet, the key its one-line error must name.
#[test]
fn settings_whose_f32_image_overflows_are_refused_naming_the_key() {
    let camera = |keys: &str| {
        format!("[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[camera]\n{keys}\n")
    };
    let cases = [
        (camera("eye = [1e200, 0.0, 0.0]"), "camera eye"),
        (camera("eye = [0.0, 0.0, 2e9]"), "camera eye"),
        (camera("fov_y = 1e-5"), "fov_y"),
        (
            camera("projection = \"orthographic\"\northo_height = 1e-300"),
            "ortho_height",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\nopacity_unit = 1e-40\n".to_owned(),
            "transfer.opacity_unit",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1e300,1,1, 0.1]]\n".to_owned(),
            "transfer.points[0]",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[shading]\nspecular = 1e300\n".to_owned(),
            "shading.specular",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[shading]\nambient = 1e13\n".to_owned(),
            "shading.ambient",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[shading]\nshininess = 1e300\n".to_owned(),
            "shading.shininess",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[shadow]\nlight_dir = [1.0, 0.0, 0.0]\nlight_color = [1e300, 1, 1]\n".to_owned(),
            "shadow.light_color",
        ),
        (
            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[render]\nbackground = [1e300, 0, 0]\n".to_owned(),
            "render.background",
        ),
        (
            "[volume]\npath = \"v.nii\"\nwindow = [-1e308, 1e308]\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n".to_owned(),
            "volume.window",
        ),
    ];
    for (text, key) in cases {
        match Scene::parse(&text, Path::new("."), Path::new("bad.toml")) {
            Err(Error::File { message, .. }) => {
                assert!(message.contains(key), "{key}: {message}");
                assert!(!message.contains('\n'), "{message}");
                println!("{key}: {message}");
            }
            other => panic!("{key}: expected a refusal, got {:?}", other.map(|_| ())),
        }
    }
    // The library refuses them too, where they are made.
    assert!(
        dvr::transfer::TransferFunction::from_rows(&[[0.0, 1.0, 1.0, 1.0, 0.5]], 1e-40).is_err()
    );
    let volume = Volume::new([2; 3], [1.0; 3], VoxelData::F32(vec![0.0; 8])).expect("volume");
    assert!(volume.with_window([-1e308, 1e308]).is_err());
}

/// The extremes still accepted: an opacity unit of 1e-30 (opaque at any step) and 1e30
/// (transparent), emission and shading of 1e12, the narrowest view, an eye 1e9 away (where
/// the reference returns at once rather than looping): finite pixels from every method, and
/// the reference's where a budget applies.
#[test]
fn the_largest_accepted_values_render_finite_pixels() {
    with_context(|ctx| {
        let volume = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s))).expect("volume");
        let extremes = [
            "[transfer]\npoints = [[0.0, 0,0,0, 0.0], [1.0, 1,1,1, 0.5]]\nopacity_unit = 1e-30",
            "[transfer]\npoints = [[0.0, 0,0,0, 0.0], [1.0, 1,1,1, 0.5]]\nopacity_unit = 1e30",
            "[transfer]\npoints = [[0.0, 0,0,0, 0.0], [1.0, 1e12,1e12,1e12, 0.5]]\n[shading]\nspecular = 1e12\nambient = 1e12",
        ];
        for (index, tables) in extremes.iter().enumerate() {
            for method in ["slice3d", "slice2d", "raycast", "raycast-multipass"] {
                let mut scene = scene(method, "");
                let parsed = Scene::parse(
                    &format!("[volume]\nsynthetic = \"sphere\"\n{tables}\n"),
                    Path::new("."),
                    Path::new("x.toml"),
                )
                .expect("extreme scene");
                scene.transfer = parsed.transfer;
                scene.shading = parsed.shading;
                let rendered = dvr::headless::render_scene(Some(ctx), &scene, &volume)
                    .unwrap_or_else(|e| panic!("case {index} {method}: {e}"));
                let bad = rendered
                    .image
                    .pixels
                    .iter()
                    .filter(|p| p.iter().any(|c| !c.is_finite()))
                    .count();
                assert_eq!(bad, 0, "case {index} {method}: {bad} non-finite pixels");
            }
        }
        // The narrowest views against the reference.
        for (name, camera) in [
            ("fov 1e-4", "[camera]\nfov_y = 1e-4"),
            (
                "ortho 1e-6",
                "[camera]\nprojection = \"orthographic\"\northo_height = 1e-6",
            ),
        ] {
            let narrow = Scene::parse(
                &format!("[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n{camera}\neye = [1.2, 0.8, 1.9]\nwidth = 24\nheight = 24\n"),
                Path::new("."),
                Path::new("narrow.toml"),
            )
            .expect("narrow");
            for method in ["slice3d", "raycast-multipass"] {
                let mut scene = scene(method, "");
                scene.camera = narrow.camera;
                let label = format!("{name} {method}").replace(' ', "-");
                checked(ctx, &scene, &volume, &label);
            }
        }
    });
    let mut far = scene("reference", "");
    far.camera.eye = glam::DVec3::new(0.0, 0.0, 1e9);
    let volume = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s))).expect("volume");
    let started = std::time::Instant::now();
    let image = dvr::headless::render_scene(None, &far, &volume)
        .expect("reference")
        .image;
    assert!(started.elapsed().as_secs() < 30);
    assert!(image.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));
}

/// A 1x1x1 volume, a single-point and an all-zero transfer function, the eye on a face, on an
/// axis and on a face diagonal: every GPU method within the reference's error budget.
/// slice3d's single-point case failed (a grazing corner pixel off by 0.11, its ray between two
/// planes) until its proxies grew to reach such rays.
#[test]
fn degenerate_volumes_and_special_views_render_as_the_reference_does() {
    // One voxel's own window is [0.7, 0.7], s = 0 (nothing to see): under [0, 1] it is a
    // constant medium at s = 0.7.
    let one = Volume::new([1; 3], [1.0; 3], VoxelData::F32(vec![0.7]))
        .and_then(|v| v.with_window([0.0, 1.0]))
        .expect("volume");
    let ball = radial([SIDE; 3], [1.0; 3]);
    let cases: Vec<(&str, Volume, &str)> = vec![
        ("1x1x1", one, ""),
        (
            "single point",
            ball.clone(),
            "points = [[0.5, 1.0,0.5,0.2, 0.05]]",
        ),
        (
            "all zero",
            ball.clone(),
            "points = [[0.0, 1,1,1, 0.0], [1.0, 1,1,1, 0.0]]",
        ),
        ("eye on a face", ball.clone(), "eye = [0.0, 0.0, 0.5]"),
        ("eye on an axis", ball.clone(), "eye = [0.0, 0.0, 2.5]"),
        ("eye on a diagonal", ball, "eye = [1.8, 1.8, 0.0]"),
    ];
    with_context(|ctx| {
        for (name, volume, change) in &cases {
            for method in ["slice2d", "raycast", "raycast-multipass", "slice3d"] {
                let mut scene = scene(method, "");
                if let Some(points) = change.strip_prefix("points = ") {
                    let parsed = Scene::parse(
                        &format!(
                            "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = {points}\n"
                        ),
                        Path::new("."),
                        Path::new("tf.toml"),
                    )
                    .expect("tf");
                    scene.transfer = parsed.transfer;
                }
                if let Some(eye) = change.strip_prefix("eye = ") {
                    let v: Vec<f64> = eye
                        .trim_matches(['[', ']'])
                        .split(',')
                        .map(|c| c.trim().parse().expect("coordinate"))
                        .collect();
                    scene.camera.eye = glam::DVec3::new(v[0], v[1], v[2]);
                }
                let label = format!("{name} {method}").replace(' ', "-");
                checked(ctx, &scene, volume, &label);
            }
        }
    });
}

const GPU_METHODS: [&str; 4] = ["slice3d", "slice2d", "raycast", "raycast-multipass"];

/// A radial ramp `1 - r` over a `dims` volume of `spacing`, `r` the distance from the centre
/// in the box's half-extents.
fn radial(dims: [u32; 3], spacing: [f64; 3]) -> Volume {
    let n = dims.map(|d| d as usize);
    let mut values = Vec::with_capacity(n[0] * n[1] * n[2]);
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let c = |x: usize, m: usize| (x as f64 + 0.5) / m as f64 * 2.0 - 1.0;
                let r = (c(i, n[0]).powi(2) + c(j, n[1]).powi(2) + c(k, n[2]).powi(2)).sqrt();
                values.push((1.0 - r).max(0.0) as f32);
            }
        }
    }
    Volume::new(dims, spacing, VoxelData::F32(values)).expect("volume")
}

/// A ramp along x, `(i + 1/2) / n`: no face of the box is empty.
fn ramp_along_x() -> Volume {
    let n = SIDE as usize;
    let values = (0..n * n * n)
        .map(|index| ((index % n) as f64 + 0.5) as f32 / n as f32)
        .collect();
    Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(values)).expect("volume")
}

/// `camera` (TOML keys of `[camera]`) over the sphere scene's.
fn with_camera(mut scene: Scene, camera: &str) -> Scene {
    if camera.is_empty() {
        return scene;
    }
    let parsed = Scene::parse(
        &format!("[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[camera]\nwidth = 24\nheight = 24\n{camera}\n"),
        Path::new("."),
        Path::new("camera.toml"),
    )
    .expect("camera");
    scene.camera = parsed.camera;
    scene
}

/// Volumes one voxel thick on one axis (512x512x1) and on two (1x1x512), spacings of
/// (1, 1, 20) and (1e-3, 1, 1), and the views issue 16 lists: the eye on one of slice2d's
/// planes inside the box, rays grazing a face that is not empty, eyes 1e4 box units away
/// (perspective and orthographic) and farther (1e6 perspective, 1e8 orthographic: single-pass
/// raycast was 0.24 off at 1e6 and slice3d wrong at 1e8 until they stopped measuring from the
/// eye), 170° and 178° views from inside the box and a 179° one from outside. Every GPU method
/// within the reference's budget (docs/MODEL.md: slice3d's planes are as far apart along each
/// ray as they are there, the samples of a ray's first and last segments may lie anywhere in
/// them, and f32 rounds the span's ends), but what is refused: slice2d from inside at 170° and
/// 178°, where some of its rays run parallel to its planes within the eye's slab and no plane
/// stands for them, and slice3d at 178° from inside and 179° from outside, whose oblique rays
/// would meet its planes 81 and 29 times farther apart than the step (at 178°, RMSE 0.42;
/// raycast 7e-5).
#[test]
fn thin_volumes_anisotropic_spacings_and_extreme_views_render_as_the_reference_does() {
    let ball = radial([SIDE; 3], [1.0; 3]);
    let cases: Vec<(&str, Volume, &str)> = vec![
        ("512x512x1", radial([512, 512, 1], [1.0; 3]), ""),
        // A rod 1/256 of the box wide: an orthographic view 0.01 high sees it 10 pixels wide.
        (
            "1x1x512",
            radial([1, 1, 512], [1.0; 3]),
            "eye = [1.0, 0.6, 1.1]\ntarget = [0.0, 0.0, 0.2]\nprojection = \"orthographic\"\northo_height = 0.01",
        ),
        ("spacing 1,1,20", radial([SIDE; 3], [1.0, 1.0, 20.0]), ""),
        ("spacing 1e-3,1,1", radial([SIDE; 3], [1e-3, 1.0, 1.0]), ""),
        (
            "eye on a slice2d plane",
            ball.clone(),
            "eye = [0.1, 0.05, 0.01]\ntarget = [0.4, 0.3, -1.0]\nfov_y = 90",
        ),
        (
            "grazing a face",
            ramp_along_x(),
            "eye = [2.5, 0.5, 0.3]\ntarget = [0.0, 0.5, 0.0]\nfov_y = 60",
        ),
        (
            "perspective 1e4 away",
            ball.clone(),
            "eye = [0.0, 3e3, 9.539e3]\nfov_y = 0.0137",
        ),
        (
            "orthographic 1e4 away",
            ball.clone(),
            "eye = [0.0, 3e3, 9.539e3]\nprojection = \"orthographic\"\northo_height = 2.5",
        ),
        (
            "perspective 1e6 away",
            ball.clone(),
            "eye = [0.0, 3e5, 9.539e5]\nfov_y = 1.4e-4",
        ),
        (
            "orthographic 1e8 away",
            ball.clone(),
            "eye = [0.0, 3e7, 9.539e7]\nprojection = \"orthographic\"\northo_height = 2.5",
        ),
        (
            "fov 170 inside",
            ball.clone(),
            "eye = [0.1, 0.05, 0.3]\nfov_y = 170",
        ),
        (
            "fov 178 inside",
            ball.clone(),
            "eye = [0.1, 0.05, 0.3]\nfov_y = 178",
        ),
        ("fov 179 outside", ramp_along_x(), "eye = [0.02, 0.01, 0.55]\ntarget = [0.0, 0.0, 0.0]\nfov_y = 179"),
    ];
    with_context(|ctx| {
        for (name, volume, camera) in &cases {
            for method in GPU_METHODS {
                let scene = with_camera(scene(method, ""), camera);
                let label = format!("{name} {method}").replace([' ', ','], "-");
                // slice2d: rays parallel to its planes from inside their slab; slice3d: rays
                // meeting its planes more than 20 times farther apart than the step.
                let refused = matches!(
                    (*name, method),
                    ("fov 170 inside" | "fov 178 inside", "slice2d")
                        | ("fov 178 inside" | "fov 179 outside", "slice3d")
                );
                if refused {
                    let refusal = dvr::headless::render_scene(Some(ctx), &scene, volume)
                        .err()
                        .unwrap_or_else(|| panic!("{label}: rendered"))
                        .to_string();
                    let key = format!("render.method = \"{method}\"");
                    assert!(refusal.contains(&key), "{refusal}");
                    assert!(refusal.contains("camera.fov_y"), "{refusal}");
                    println!("{label}: {refusal}");
                    continue;
                }
                checked(ctx, &scene, volume, &label);
            }
        }
    });
}

/// `scene` checked against the reference within its budget (panicking with `label` where it
/// is not), its summary printed.
fn checked(
    ctx: &dvr::vulkan::Context,
    scene: &Scene,
    volume: &Volume,
    label: &str,
) -> dvr::testing::ReferenceCheck {
    let check = check_against_reference(ctx, scene, volume, label, &output_dir())
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    println!("{label}: {}", check.comparison.summary());
    check
}

/// How many pixels of `image` have an opacity above 0.01: what sees the medium.
fn pixels_seeing(image: &dvr::output::FloatImage) -> usize {
    image.pixels.iter().filter(|p| p[3] > 0.01).count()
}

/// `scene` rendered with its method and by the reference, exactly.
fn render_and_reference(
    ctx: &dvr::vulkan::Context,
    scene: &Scene,
    volume: &Volume,
    label: &str,
) -> (dvr::headless::Rendered, dvr::output::FloatImage) {
    let rendered = dvr::headless::render_scene(Some(ctx), scene, volume)
        .unwrap_or_else(|e| panic!("{label}: {e}"));
    let exact = dvr::reference::render_reference(
        volume,
        &scene.transfer,
        &scene.camera,
        scene.render.compositing,
        &dvr::headless::reference_options(scene, volume),
    )
    .expect("reference");
    (rendered, exact)
}

/// A constant medium of opacity `a` per opacity unit (1/256), colour (0.8, 0.4, 0.2), over a
/// 16³ volume, rendered with `method` at `step`.
fn constant_medium(method: &str, a: f64, render: &str) -> Scene {
    let text = format!(
        "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 0.8,0.4,0.2, {a}], [1.0, 0.8,0.4,0.2, {a}]]\n[camera]\neye = [1.2, 0.8, 1.9]\nwidth = 24\nheight = 24\n[render]\nmethod = \"{method}\"\n{render}\n"
    );
    Scene::parse(&text, Path::new("."), Path::new("medium.toml")).expect("medium")
}

/// Opacity near 0: a = 1e-6 per opacity unit, sampled every 1/256 (about 400 samples along
/// the longest rays; opacities of 3.4e-4 at most). In rgba32f the image keeps its relative accuracy: within 1e-4 of the
/// closed form `1 - (1 - a)^(L/u)` (the reference's, exact for a constant medium) on every
/// pixel whose opacity is at least a tenth of the largest; against f32's `3 sqrt(n)` half
/// units in the last place for n = 400 blends (4e-6) and the correction's 2.6e-7. The ray
/// casters' 1.4e-2 (transmittance kept in f32 next to 1) failed this. rgba16f does not keep
/// it (docs/ACCURACY.md): its bound is the coherent sum of its roundings.
#[test]
fn a_nearly_transparent_medium_keeps_its_relative_accuracy_in_float_targets() {
    with_context(|ctx| {
        let volume = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s))).expect("volume");
        for framebuffer in ["rgba32f", "rgba16f"] {
            for method in GPU_METHODS {
                let scene = constant_medium(
                    method,
                    1e-6,
                    &format!("step = 0.00390625\nframebuffer = \"{framebuffer}\""),
                );
                let label = format!("a=1e-6 {method} {framebuffer}").replace(' ', "-");
                let (rendered, exact) = render_and_reference(ctx, &scene, &volume, &label);
                let largest = exact.pixels.iter().map(|p| p[3]).fold(0.0f32, f32::max);
                assert!(largest > 2e-4, "{label}: largest opacity {largest}");
                let relative = rendered
                    .image
                    .pixels
                    .iter()
                    .zip(&exact.pixels)
                    .filter(|(_, e)| e[3] >= 0.1 * largest)
                    .flat_map(|(a, e)| (0..4).map(move |c| f64::from((a[c] - e[c]).abs() / e[c])))
                    .fold(0.0f64, f64::max);
                println!("{label}: largest opacity {largest:.3e}, relative error {relative:.2e}");
                // rgba16f: each blend of the same tiny increment rounds the same way, so its
                // errors add up rather than cancel: n half units in the last place (2^-11
                // relative) for n = 887 blends along the box's diagonal.
                let bound = if framebuffer == "rgba32f" {
                    1e-4
                } else {
                    887.0 * 2.0f64.powi(-11)
                };
                assert!(relative <= bound, "{label}: relative error {relative:e}");
            }
        }
    });
}

/// Opacity exactly 1: an opaque medium. Every pixel whose ray enters the box is the medium's
/// colour with opacity 1, exactly (to the target's rounding of it, once), in every GPU method, front to
/// back and back to front, in every target format; the ray casters also with early
/// termination at exactly 1.0 (they stop where transmittance is 0).
#[test]
fn an_opaque_medium_renders_its_colour_exactly() {
    with_context(|ctx| {
        let volume = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s))).expect("volume");
        for framebuffer in ["rgba32f", "rgba16f", "rgba8"] {
            for compositing in ["under", "over"] {
                for (method, termination) in [
                    ("slice3d", ""),
                    ("slice2d", ""),
                    ("raycast", ""),
                    ("raycast", "early_termination = 1.0"),
                    ("raycast-multipass", "early_termination = 1.0"),
                ] {
                    let scene = constant_medium(
                        method,
                        1.0,
                        &format!("step = 0.02\nframebuffer = \"{framebuffer}\"\ncompositing = \"{compositing}\"\n{termination}"),
                    );
                    let label =
                        format!("opaque {method} {framebuffer} {compositing} {termination}");
                    let rendered = dvr::headless::render_scene(Some(ctx), &scene, &volume)
                        .unwrap_or_else(|e| panic!("{label}: {e}"));
                    let exact = dvr::headless::render_scene(
                        None,
                        &Scene {
                            render: dvr::scene::RenderSettings {
                                method: dvr::model::Method::Reference,
                                ..scene.render.clone()
                            },
                            ..scene.clone()
                        },
                        &volume,
                    )
                    .expect("reference")
                    .image;
                    let mut covered = 0;
                    for (a, e) in rendered.image.pixels.iter().zip(&exact.pixels) {
                        // Where the ray enters the box (a silhouette pixel's span may be too
                        // short for the reference to reach opacity 1 in f32).
                        let expected = if e[3] == 1.0 {
                            covered += 1;
                            [0.8, 0.4, 0.2, 1.0]
                        } else if e[3] == 0.0 {
                            [0.0; 4]
                        } else {
                            continue;
                        };
                        // The target's own rounding of the value, once.
                        let (half_ulp, relative) = scene.render.framebuffer.half_ulp();
                        for c in 0..4 {
                            let rounding = if relative {
                                half_ulp * expected[c]
                            } else {
                                half_ulp
                            };
                            assert!(
                                (f64::from(a[c]) - expected[c]).abs() <= rounding + 1e-7,
                                "{label}: {a:?} against {expected:?}"
                            );
                        }
                    }
                    assert!(covered > 100, "{label}: {covered} pixels see the box");
                }
            }
        }
    });
}

/// A constant medium seen along an axis, orthographic, from the box's centre and from outside,
/// at steps that put a plane exactly on the exit face (from outside at step 0.4, the third of
/// three planes; slice3d counted the last stretch twice there, 20 % too much optical depth,
/// off by 3.7e-3) or the faces midway between planes, and along a face diagonal where the
/// middles of the edges' spans fall exactly between two planes. Every GPU method gives the closed form
/// (the reference's, exact for a constant medium) to f32 rounding: 1e-5 on every channel.
#[test]
fn planes_exactly_on_the_box_faces_tile_each_ray_exactly() {
    with_context(|ctx| {
        let volume = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s))).expect("volume");
        for (camera, sampling) in [
            (
                "eye = [0.0, 0.0, 0.0]\ntarget = [0.0, 0.0, -1.0]",
                "step = 0.4",
            ),
            (
                "eye = [0.0, 0.0, 0.0]\ntarget = [0.0, 0.0, -1.0]",
                "step = 0.25",
            ),
            (
                "eye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]",
                "step = 0.4",
            ),
            (
                "eye = [0.0, 0.0, 3.0]\ntarget = [0.0, 0.0, 0.0]",
                "step = 0.5",
            ),
            // Along a face diagonal with an even count: the rays through the side edges enter
            // and leave symmetrically, their spans' middles exactly between two planes.
            (
                "eye = [3.0, 3.0, 0.0]\ntarget = [0.0, 0.0, 0.0]",
                "slices = 8",
            ),
        ] {
            for method in GPU_METHODS {
                // Without early termination, whose dropped remainder is not f32 rounding.
                let mut scene = constant_medium(
                    method,
                    0.02,
                    &format!("{sampling}\nframebuffer = \"rgba32f\"\nearly_termination = 1.0"),
                );
                scene = with_camera(
                    scene,
                    &format!("{camera}\nprojection = \"orthographic\"\northo_height = 2.5"),
                );
                let label = format!("faces {method} {sampling} {}", camera.replace('\n', " "));
                let (rendered, exact) = render_and_reference(ctx, &scene, &volume, &label);
                let bounds = CompareBounds::uniform(1e-5);
                let comparison = check_images(
                    &label.replace([' ', '[', ']', ',', '='], "-"),
                    &rendered.image,
                    &exact,
                    &bounds,
                    &output_dir(),
                );
                match comparison {
                    Ok(c) => println!("{label}: {}", c.summary()),
                    Err(e) => panic!("{label}: {e}"),
                }
            }
        }
    });
}

/// A window with `lo = hi` (docs/MODEL.md §1): `s` is 1 where the reconstructed value exceeds `lo`, else
/// 0, a step across the surface `v = lo`. At 64² every method failed the budget on 5 to 7
/// pixels, up to 1100 times over (a surface crossed within a step weighs by where the grid
/// falls; a sliver thinner than the step is missed or given a whole step), until it bounded
/// both (docs/MODEL.md, "grid phase" and "features thinner than the step"). Every GPU method
/// within the reference's budget at 24², 32², 48² and 64², on
/// a ball of radius 1/2 (`lo = hi = 0.5` over the radial ramp) and a constant volume under a
/// window at a value below its own (s = 1 everywhere).
#[test]
fn a_window_with_equal_ends_renders_the_step_the_reference_does() {
    with_context(|ctx| {
        let ball = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s)))
            .expect("volume")
            .with_window([0.5, 0.5])
            .expect("window");
        // A constant volume's own window is [0.25, 0.25], s = 0 everywhere; under one below
        // its value, s = 1 everywhere.
        let constant =
            Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(vec![0.25; 4096])).expect("volume");
        assert_eq!(constant.window(), [0.25, 0.25]);
        let constant = constant.with_window([0.2, 0.2]).expect("window");
        for (name, volume) in [("ball", &ball), ("constant", &constant)] {
            for (method, size) in GPU_METHODS
                .iter()
                .flat_map(|m| [(*m, 24), (*m, 32), (*m, 48), (*m, 64)])
            {
                let mut scene = scene(method, "");
                (scene.camera.width, scene.camera.height) = (size, size);
                let label = format!("lo=hi {name} {method} {size}").replace(' ', "-");
                let check = checked(ctx, &scene, volume, &label);
                let seen = pixels_seeing(&check.reference);
                assert!(seen > 50, "{label}: {seen} pixels see the medium");
            }
        }
    });
}

/// NaN and infinite voxels (docs/FORMATS.md): a reader sets them to the data's smallest finite
/// value, the default window's low end, with a warning that counts them. A 16³ ramp in an
/// NRRD file with 40 NaN, 20 +Inf and 20 -Inf voxels through the ball: every GPU method
/// renders finite pixels within the reference's budget.
#[test]
fn nan_and_infinite_voxels_render_as_the_low_end() {
    let dir = output_dir().join("extremes-non-finite");
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("holes.nrrd");
    let mut values = ramp(|s| s);
    for (index, value) in values
        .iter_mut()
        .enumerate()
        .skip(1500)
        .step_by(13)
        .take(80)
    {
        *value = match index % 4 {
            0 | 1 => f32::NAN,
            2 => f32::INFINITY,
            _ => f32::NEG_INFINITY,
        };
    }
    let mut bytes = format!(
        "NRRD0004\ntype: float\ndimension: 3\nsizes: {SIDE} {SIDE} {SIDE}\nencoding: raw\nendian: little\n\n"
    )
    .into_bytes();
    bytes.extend(values.iter().flat_map(|v| v.to_le_bytes()));
    std::fs::write(&path, bytes).expect("write");
    let loaded = dvr::volume::load(&path).expect("load");
    assert!(
        loaded
            .warnings
            .iter()
            .any(|w| w.contains("80 of 4096 voxels")),
        "{:?}",
        loaded.warnings
    );
    with_context(|ctx| {
        for method in GPU_METHODS {
            let scene = scene(method, "");
            let label = format!("non-finite {method}").replace(' ', "-");
            let check = checked(ctx, &scene, &loaded.volume, &label);
            let finite = check
                .rendered
                .image
                .pixels
                .iter()
                .all(|p| p.iter().all(|c| c.is_finite()));
            assert!(finite, "{label}: non-finite pixels");
        }
    });
}

/// Colours above 1 (HDR emission, 8 in the brightest channel): accepted, unclamped in float
/// targets, and written unclamped by `dvr render --exr`. The EXR of every GPU method, in
/// rgba32f and rgba16f, matches the reference within its budget and exceeds 1 where the
/// reference does; rgba8 holds [0, 1] and the budget compares it with the clamped reference.
/// It runs the `dvr` binary (the `cli` feature).
#[cfg(feature = "cli")]
#[test]
fn hdr_colours_stay_unclamped_through_float_targets_and_exr() {
    let dir = output_dir().join("extremes-hdr");
    std::fs::create_dir_all(&dir).expect("dir");
    with_context(|ctx| {
        for framebuffer in ["rgba32f", "rgba16f", "rgba8"] {
            for method in GPU_METHODS {
                let text = format!(
                    "[volume]\nsynthetic = \"sphere\"\nsize = [{SIDE}, {SIDE}, {SIDE}]\n[transfer]\npoints = [[0.0, 0,0,0, 0.0], [0.5, 8.0,2.0,0.5, 0.05], [1.0, 8,4,1, 0.3]]\n[camera]\neye = [1.2, 0.8, 1.9]\nwidth = 24\nheight = 24\n[render]\nmethod = \"{method}\"\nstep = 0.02\nframebuffer = \"{framebuffer}\"\n"
                );
                let label = format!("hdr {method} {framebuffer}").replace(' ', "-");
                let scene_path = dir.join(format!("{label}.toml"));
                std::fs::write(&scene_path, &text).expect("scene");
                let exr = dir.join(format!("{label}.exr"));
                let output = common::run_dvr(
                    &[
                        "render",
                        scene_path.to_str().expect("path"),
                        "--output",
                        dir.join(format!("{label}.png")).to_str().expect("path"),
                        "--exr",
                        exr.to_str().expect("path"),
                    ],
                    &dir,
                );
                assert!(
                    output.status.success(),
                    "{label}: {}",
                    String::from_utf8_lossy(&output.stderr)
                );
                let written = dvr::testing::load_image(&exr).expect("exr").image;
                let scene = Scene::parse(&text, &dir, &scene_path).expect("scene");
                let volume = scene.load_volume().expect("volume");
                let check = checked(ctx, &scene, &volume, &label);
                // The file holds what was rendered.
                let rendered = &check.rendered.image;
                assert_eq!(written.pixels.len(), rendered.pixels.len());
                for (w, r) in written.pixels.iter().zip(&rendered.pixels) {
                    for c in 0..4 {
                        assert!(
                            (w[c] - r[c]).abs() <= 1e-6 * r[c].abs().max(1.0),
                            "{label}: {w:?} {r:?}"
                        );
                    }
                }
                let brightest = written.pixels.iter().map(|p| p[0]).fold(0.0f32, f32::max);
                let expected = check
                    .reference
                    .pixels
                    .iter()
                    .map(|p| p[0])
                    .fold(0.0f32, f32::max);
                println!("{label}: brightest red {brightest} (reference {expected})");
                if framebuffer == "rgba8" {
                    assert!(brightest <= 1.0, "{label}: {brightest}");
                } else {
                    assert!(
                        expected > 2.0 && brightest > 2.0,
                        "{label}: {brightest} against {expected}"
                    );
                }
            }
        }
    });
}

/// A NIfTI whose `scl_slope` is f32's smallest subnormal (1e-45 rounds to 1.4e-45): its
/// values, 1.4e-45 times u16 counts, are subnormal f32. They rendered blank on the GPU (the
/// filtering and the window's map in f32 lost them) while the reference was right; the upload
/// re-centres them to the window in f64, and every GPU method renders within the budget.
#[test]
fn a_nifti_scaled_into_f32_subnormals_renders_as_the_reference_does() {
    use dvr::volume::raw::SampleType;
    let dir = volume_files::scratch("extremes", "subnormal-slope");
    let counts: Vec<f64> = ramp(|s| s)
        .iter()
        .map(|&s| (f64::from(s) * 60000.0).round())
        .collect();
    let mut header = volume_files::Nifti::new(&[SIDE as i16; 3], SampleType::U16);
    header.scl_slope = 1e-45;
    let path = dir.join("subnormal.nii");
    std::fs::write(
        &path,
        header.file(&volume_files::encode(&counts, SampleType::U16, false)),
    )
    .expect("write");
    let loaded = dvr::volume::load(&path).expect("load");
    let [lo, hi] = loaded.volume.window();
    assert!(hi > 0.0 && hi < 1e-39, "window [{lo:e}, {hi:e}]");
    with_context(|ctx| {
        for method in GPU_METHODS {
            let scene = scene(method, "");
            let label = format!("subnormal {method}").replace(' ', "-");
            let check = checked(ctx, &scene, &loaded.volume, &label);
            let seen = pixels_seeing(&check.rendered.image);
            assert!(
                seen > 50,
                "{label}: {seen} pixels see the volume, window [{lo:e}, {hi:e}]"
            );
        }
    });
}

/// Fields of view up to 179.99°, from inside the volume (the ball) and from 5e-4 above a face
/// (the ramp along x, so the rays that graze the face in see something): every GPU method
/// either renders within the reference's budget or refuses in one line naming
/// `camera.fov_y`; the ray casters never refuse. raycast-multipass rasterised the box's
/// faces against a near plane 1e-3 ahead of the eye: from inside at 179.8° the sideways
/// rays' exits lay nearer the eye plane than that, and it rendered near-black (RMSE 0.38 at
/// 179.8°, 0.91 at 179.99°); from 5e-4 above a face the entry face was clipped at every fov
/// (4.8e-3 at 170°, 0.54 at 179.99°). slice2d, from above the face, gave rays that graze it
/// to no plane (RMSE 0.18 at 178°, 0.54 at 179.99°): it now refuses rays more than 87.1° from
/// its axis, as slice3d does from the view direction. Half-angle slicing is checked in
/// [`half_angle_views_up_to_179_99_degrees_render_as_the_reference_does_or_are_refused`].
#[test]
fn views_up_to_179_99_degrees_render_as_the_reference_does_or_are_refused() {
    with_context(|ctx| {
        for fov in WIDE_FOVS {
            for (place, volume, eye, keys) in &wide_views() {
                let camera = format!("eye = {eye:?}\n{keys}fov_y = {fov}");
                for method in GPU_METHODS {
                    let scene = with_camera(scene(method, ""), &camera);
                    let label = format!("fov {fov} {place} {method}").replace(' ', "-");
                    if let Err(refusal) = dvr::headless::render_scene(Some(ctx), &scene, volume) {
                        assert!(!method.starts_with("raycast"), "{label}: {refusal}");
                        assert_refused(&label, &refusal, method);
                        continue;
                    }
                    let check = checked(ctx, &scene, volume, &label);
                    let seen = pixels_seeing(&check.reference);
                    assert!(seen > 200, "{label}: {seen} pixels see the volume");
                }
            }
        }
    });
}

/// The fields of view the wide-view tests sweep, in degrees.
const WIDE_FOVS: [f64; 7] = [170.0, 178.0, 179.0, 179.5, 179.8, 179.9, 179.99];

/// The wide-view tests' places, volumes, eyes and further `[camera]` keys.
fn wide_views() -> [(&'static str, Volume, [f64; 3], &'static str); 2] {
    [
        ("inside", radial([SIDE; 3], [1.0; 3]), [0.05, 0.02, 0.1], ""),
        (
            "outside",
            ramp_along_x(),
            [0.02, 0.01, 0.5005],
            "target = [0.0, 0.0, 0.0]\n",
        ),
    ]
}

/// `refusal` is one line that names `method` and `camera.fov_y`.
fn assert_refused(label: &str, refusal: &dvr::Error, method: &str) {
    let refusal = refusal.to_string();
    println!("{label}: {refusal}");
    assert!(!refusal.contains('\n'), "{label}: {refusal}");
    let key = format!("render.method = \"{method}\"");
    assert!(refusal.contains(&key), "{label}: {refusal}");
    assert!(refusal.contains("camera.fov_y"), "{label}: {refusal}");
}

/// Half-angle slicing (slice3d with a `[shadow]` table) over the views of
/// [`views_up_to_179_99_degrees_render_as_the_reference_does_or_are_refused`], with the light
/// along the view direction (its slices are then the view's) and from the side: refused in
/// one line, or within RMSE 0.05 and 0.2 on every pixel of the reference with shadows (no
/// budget models the light buffer; it measured RMSE 2.5e-2 and max 8.9e-2 at 170° with the
/// light along the view). It drew every view: with the light from the side (78° off the view)
/// its slices' axis lies 39° off the view's, and some rays ran against the slices' order from
/// 90° on (from inside: RMSE 2.2e-2 but a pixel off by 1.0 at 90°, RMSE 0.089 at 170°, 0.39
/// at 179.8°, 0.52 at 179.99°).
#[test]
fn half_angle_views_up_to_179_99_degrees_render_as_the_reference_does_or_are_refused() {
    let bounds = CompareBounds {
        rmse: Some(0.05),
        ..CompareBounds::uniform(0.2)
    };
    with_context(|ctx| {
        for fov in WIDE_FOVS {
            for (place, volume, eye, keys) in &wide_views() {
                let camera = format!("eye = {eye:?}\n{keys}fov_y = {fov}");
                // The light along the view (from the eye towards the origin), or from the side.
                let along = format!("{:?}", eye.map(|c| -c));
                for (name, light) in [("along", along.as_str()), ("side", "[0.3, -1.0, -0.2]")] {
                    let mut scene = with_camera(scene("slice3d", ""), &camera);
                    let text = format!("[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1,1,1, 0.1]]\n[shadow]\nlight_dir = {light}\n");
                    scene.shadow = Scene::parse(&text, Path::new("."), Path::new("shadow.toml"))
                        .expect("shadow")
                        .shadow;
                    let label =
                        format!("fov {fov} {place} halfangle light {name}").replace(' ', "-");
                    let rendered = match dvr::headless::render_scene(Some(ctx), &scene, volume) {
                        Ok(rendered) => rendered,
                        Err(refusal) => {
                            // Along the view, its slices are slice3d's, which draws 170°.
                            assert!(fov > 170.0 || name == "side", "{label}: {refusal}");
                            assert_refused(&label, &refusal, "halfangle");
                            continue;
                        }
                    };
                    let exact = dvr::reference::render_reference(
                        volume,
                        &scene.transfer,
                        &scene.camera,
                        scene.render.compositing,
                        &dvr::headless::reference_options(&scene, volume),
                    )
                    .expect("reference");
                    let comparison =
                        check_images(&label, &rendered.image, &exact, &bounds, &output_dir())
                            .unwrap_or_else(|e| panic!("{label}: {e}"));
                    println!("{label}: {}", comparison.summary());
                }
            }
        }
    });
}

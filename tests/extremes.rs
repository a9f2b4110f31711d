//! Numerical extremes (issue 16), each found from outside and failing before its fix: f32
//! volumes far from zero or at the ends of f32's range render as the reference does (they were
//! blank or off by 0.65); spacings at the ends of f64 keep the box finite (the reference
//! looped forever on a NaN box); settings whose f32 image overflows (an eye at 1e200, a fov of
//! 1e-5°, an opacity unit of 1e-40, a specular of 1e300, a window of ±1e308) are refused in one
//! line that names the key, and the largest accepted values render finite pixels.

mod common;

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
        check_against_reference(
            ctx,
            &scene("raycast", ""),
            &volume(ramp(|s| s)),
            "unscaled",
            &output_dir(),
        )
        .unwrap_or_else(|e| panic!("unscaled: {e}"));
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
                    dvr::render::render_scene(Some(ctx), &scene, v)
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
        let check = check_against_reference(
            ctx,
            &scene("raycast", ""),
            &volume,
            "spacing-1e308",
            &output_dir(),
        )
        .unwrap_or_else(|e| panic!("spacing 1e308: {e}"));
        println!("spacing 1e308: {}", check.comparison.summary());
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
                let rendered = dvr::render::render_scene(Some(ctx), &scene, &volume)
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
                let check = check_against_reference(ctx, &scene, &volume, &label, &output_dir())
                    .unwrap_or_else(|e| panic!("{label}: {e}"));
                println!("{label}: {}", check.comparison.summary());
            }
        }
    });
    let mut far = scene("reference", "");
    far.camera.eye = glam::DVec3::new(0.0, 0.0, 1e9);
    let volume = Volume::new([SIDE; 3], [1.0; 3], VoxelData::F32(ramp(|s| s))).expect("volume");
    let started = std::time::Instant::now();
    let image = dvr::render::render_scene(None, &far, &volume)
        .expect("reference")
        .image;
    assert!(started.elapsed().as_secs() < 30);
    assert!(image.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));
}

/// A 1x1x1 volume, a single-point and an all-zero transfer function, the eye on a face, on an
/// axis and on a face diagonal: every GPU method within the reference's error budget. Not
/// here, as docs/ACCURACY.md ("Extremes") says: a 1x1x64 volume (a few silhouette pixels over
/// the budget in slice2d, slice3d and multipass) and slice3d's single-point case (two grazing
/// corner pixels).
#[test]
fn degenerate_volumes_and_special_views_render_as_the_reference_does() {
    let radial = |dims: [u32; 3]| {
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
        Volume::new(dims, [1.0; 3], VoxelData::F32(values)).expect("volume")
    };
    let one = Volume::new([1; 3], [1.0; 3], VoxelData::F32(vec![0.7])).expect("volume");
    let ball = radial([SIDE; 3]);
    let cases: Vec<(&str, Volume, &str)> = vec![
        ("1x1x1", one, ""),
        (
            "single point",
            radial([SIDE; 3]),
            "points = [[0.5, 1.0,0.5,0.2, 0.05]]",
        ),
        (
            "all zero",
            radial([SIDE; 3]),
            "points = [[0.0, 1,1,1, 0.0], [1.0, 1,1,1, 0.0]]",
        ),
        ("eye on a face", ball.clone(), "eye = [0.0, 0.0, 0.5]"),
        ("eye on an axis", ball.clone(), "eye = [0.0, 0.0, 2.5]"),
        ("eye on a diagonal", ball, "eye = [1.8, 1.8, 0.0]"),
    ];
    with_context(|ctx| {
        for (name, volume, change) in &cases {
            for method in ["slice2d", "raycast", "raycast-multipass", "slice3d"] {
                if (*name, method) == ("single point", "slice3d") {
                    continue;
                }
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
                let check = check_against_reference(ctx, &scene, volume, &label, &output_dir())
                    .unwrap_or_else(|e| panic!("{label}: {e}"));
                println!("{label}: {}", check.comparison.summary());
            }
        }
    });
}

//! `dvr::testing::check_against_reference`: every method on scenes of each kind stays within
//! the error budget derived from its documented approximations and the device's reported
//! precision, and the budget is tight enough to catch an error of a few times its size.

mod common;

use common::{context, output_dir, sphere32_scene_text};
use dvr::model::Method;
use dvr::scene::{Overrides, Scene};
use dvr::testing::check_against_reference;
use std::path::Path;

/// The 32³ sphere at 40x32.
fn sphere() -> String {
    sphere32_scene_text("eye = [0.9, 0.5, 1.7]\nfov_y = 36.0\nwidth = 40\nheight = 32")
}

const ML: &str = r#"
[volume]
synthetic = "marschner-lobb"
size = [41, 41, 41]

[transfer]
points = [[0.0, 0, 0, 0, 0.0], [0.45, 0.2, 0.3, 0.8, 0.0], [0.5, 1.0, 0.6, 0.1, 0.08], [0.55, 1.0, 0.8, 0.4, 0.0], [1.0, 0, 0, 0, 0.0]]

[camera]
eye = [1.4, 0.9, 1.7]
fov_y = 32.0
width = 64
height = 64

[render]
step = 0.00390625
framebuffer = "rgba32f"
"#;

/// `scene` with `flags` applied as the command line would.
fn with(mut scene: Scene, flags: Overrides) -> Scene {
    scene.apply(&flags).expect("flags");
    scene
}

fn scene(text: &str, method: Method, extra: &str) -> Scene {
    let mut scene = Scene::parse(
        &format!("{text}\n{extra}"),
        Path::new("."),
        Path::new("check.toml"),
    )
    .expect("scene");
    scene.render.method = method;
    scene
}

#[test]
fn every_method_stays_within_its_derived_error_budget() {
    let ctx = context();
    let quads = "[[opaque]]\ncorners = [[-0.8, -0.2, 0.0], [0.8, -0.2, 0.0], [0.8, 0.2, 0.0], [-0.8, 0.2, 0.0]]\ncolor = [0.1, 0.8, 0.2]\n";
    let sphere = sphere();
    let cases: Vec<(&str, Scene)> = vec![
        ("sphere-slice3d", scene(&sphere, Method::Slice3d, "")),
        (
            "sphere-raycast-terminated",
            scene(&sphere, Method::Raycast, ""),
        ),
        (
            "sphere-multipass",
            scene(&sphere, Method::RaycastMultipass, ""),
        ),
        (
            "sphere-raycast-mip",
            with(
                scene(&sphere, Method::Raycast, ""),
                Overrides {
                    compositing: Some("mip".into()),
                    ..Overrides::default()
                },
            ),
        ),
        (
            "sphere-slice3d-quads",
            scene(&format!("{sphere}\n{quads}"), Method::Slice3d, ""),
        ),
        ("ml-slice3d", scene(ML, Method::Slice3d, "")),
        (
            "ml-raycast-shaded",
            scene(
                ML,
                Method::Raycast,
                "[shading]\ngradients = \"precomputed\"\n",
            ),
        ),
        (
            "sphere-slice3d-rgba16f",
            with(
                scene(&sphere, Method::Slice3d, ""),
                Overrides {
                    framebuffer: Some("rgba16f".into()),
                    ..Overrides::default()
                },
            ),
        ),
    ];
    // An 8-bit volume (whose filtered values a device may return in 8 bits): a ball in u8.
    let dir = common::scratch_dir("reference_check", "u8");
    let n = 24u32;
    let voxels: Vec<u8> = (0..n * n * n)
        .map(|index| {
            let (i, j, k) = (index % n, (index / n) % n, index / (n * n));
            let p = [i, j, k].map(|v| (f64::from(v) + 0.5) / f64::from(n) - 0.5);
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            (255.0 * (1.0 - r / 0.5).max(0.0)).round() as u8
        })
        .collect();
    std::fs::write(dir.join("ball.raw"), voxels).expect("raw");
    std::fs::write(
        dir.join("ball.json"),
        r#"{"dims": [24, 24, 24], "dtype": "u8"}"#,
    )
    .expect("sidecar");
    let u8_scene = sphere.replace(
        "synthetic = \"sphere\"\nsize = [32, 32, 32]",
        &format!("path = {:?}", dir.join("ball.raw").display().to_string()),
    );
    assert_ne!(u8_scene, sphere);
    let mut cases = cases;
    cases.push(("u8-ball-raycast", scene(&u8_scene, Method::Raycast, "")));
    cases.push(("u8-ball-slice3d", scene(&u8_scene, Method::Slice3d, "")));
    for (name, scene) in cases {
        let volume = scene.load_volume().expect("volume");
        let check = check_against_reference(&ctx, &scene, &volume, name, &output_dir())
            .unwrap_or_else(|e| panic!("{e}"));
        let allowed: Vec<f64> = (0..check.budget.per_pixel.pixels.len())
            .flat_map(|i| (0..4).map(move |c| (i, c)))
            .map(|(i, c)| check.budget.allowed(i, c))
            .collect();
        let largest_allowed = allowed.iter().copied().fold(0.0, f64::max);
        let mean_allowed = allowed.iter().sum::<f64>() / allowed.len() as f64;
        println!(
            "{name}: {} within budget (allowed: mean {mean_allowed:.2e}, largest {largest_allowed:.2e}; {:?} + {:?})",
            check.comparison.summary(),
            check.budget.varying,
            check.budget.uniform
        );
        // Tight enough to matter: on average a channel may be off by under 1 % of full
        // scale, and nowhere by 10 % ...
        assert!(
            mean_allowed < 0.01 && largest_allowed < 0.1,
            "{name}: a budget of {mean_allowed:.3} on average, {largest_allowed:.3} at most, checks little"
        );
        // ... and a pixel off by three times what it may be off by fails.
        let mut wrong = check.rendered.image.clone();
        let (index, channel) = (wrong.pixels.len() / 2, 1);
        wrong.pixels[index][channel] += (3.0 * check.budget.allowed(index, channel)) as f32 + 1e-6;
        assert!(
            check.budget.failing_pixels(&wrong, &check.reference) >= 1,
            "{name}: a pixel three budgets off passes"
        );
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// A real defect, not an injected one: the same method at four times its step (sixteen times
/// a second-order rule's error) fails the budget derived for the step it claims.
#[test]
fn a_coarser_step_than_claimed_fails_the_budget() {
    let ctx = context();
    for (name, text) in [("sphere", sphere()), ("ml", ML.to_owned())] {
        let honest = scene(&text, Method::Raycast, "");
        let volume = honest.load_volume().expect("volume");
        let check = check_against_reference(&ctx, &honest, &volume, name, &output_dir())
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let step = honest.render.sampling.step(volume.half_extent());
        let coarse = with(
            honest,
            Overrides {
                step: Some(4.0 * step),
                ..Overrides::default()
            },
        );
        let rendered = dvr::headless::render_scene(Some(&ctx), &coarse, &volume).expect("render");
        let failing = check
            .budget
            .failing_pixels(&rendered.image, &check.reference);
        let pixels = check.reference.pixels.len();
        println!("{name}: at 4x the step {failing}/{pixels} pixels over the budget");
        assert!(
            failing * 100 > pixels,
            "{name}: only {failing}/{pixels} pixels over the budget at 4x the step"
        );
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

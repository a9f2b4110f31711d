//! Pre-interpolative classification (`transfer.classification = "pre"`, docs/MODEL.md §3):
//! every GPU method against the CPU reference of pre within the derived error budget; pre
//! differs from post where the transfer function is sharp (its trade) and equals it where the
//! transfer function is constant; a transfer-function change recorded into a host's frame
//! reclassifies; the combinations it cannot honour are refused.

mod common;

use std::path::Path;

use common::{assert_no_further, context, output_dir, scratch_dir};
use dvr::headless::{reference_options, render_scene};
use dvr::model::{Classification, Compositing, Method};
use dvr::scene::Scene;
use dvr::testing::{check_against_reference, compare, CompareBounds};

/// A Marschner-Lobb field through a narrow amber peak at s = 0.5 (sharp: pre blurs it) on
/// a soft blue ramp.
const SHARP: &str = r#"
[volume]
synthetic = "marschner-lobb"
size = [33, 33, 33]

[transfer]
points = [[0.0, 0, 0, 0, 0.0], [0.45, 0.2, 0.3, 0.8, 0.0], [0.5, 1.0, 0.6, 0.1, 0.3], [0.55, 0.2, 0.3, 0.8, 0.0], [1.0, 0.3, 0.5, 1.0, 0.04]]
classification = "pre"

[camera]
eye = [1.4, 0.9, 1.7]
fov_y = 32.0
width = 48
height = 48

[render]
step = 0.0078125
background = [0.05, 0.05, 0.1]
framebuffer = "rgba32f"
"#;

fn scene(text: &str, method: Method) -> Scene {
    let mut scene =
        Scene::parse(text, Path::new("."), Path::new("classification.toml")).expect("scene");
    scene.render.method = method;
    scene
}

#[test]
fn every_method_renders_pre_within_its_budget_against_the_pre_reference() {
    let ctx = context();
    // The peak at tests/reference_check.rs' height (0.08), and the sharp one of 0.3.
    let soft = SHARP.replace("[0.5, 1.0, 0.6, 0.1, 0.3]", "[0.5, 1.0, 0.6, 0.1, 0.08]");
    let rgba8 = soft.replace(
        "classification = \"pre\"",
        "classification = \"pre\"\nclassified_format = \"rgba8\"",
    );
    let shaded = format!("{soft}\n[shading]\n");
    let ortho = soft.replace(
        "fov_y = 32.0",
        "projection = \"orthographic\"\northo_height = 1.6",
    );
    let cases = [
        ("pre-raycast", scene(&soft, Method::Raycast)),
        ("pre-multipass", scene(&soft, Method::RaycastMultipass)),
        ("pre-sharp-raycast", scene(SHARP, Method::Raycast)),
        ("pre-rgba8-raycast", scene(&rgba8, Method::Raycast)),
        ("pre-rgba8-slice3d", scene(&fine(&rgba8), Method::Slice3d)),
        ("pre-shaded-raycast", scene(&shaded, Method::Raycast)),
        ("pre-ortho-raycast", scene(&ortho, Method::Raycast)),
    ];
    let mut failures = Vec::new();
    for (name, scene) in cases {
        let volume = scene.load_volume().expect("volume");
        match check_against_reference(&ctx, &scene, &volume, name, &output_dir()) {
            Ok(check) => println!(
                "{name}: {} within budget {:?} + {:?}",
                check.comparison.summary(),
                check.budget.varying,
                check.budget.uniform
            ),
            Err(e) => failures.push(e.to_string()),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// Slicing at the finer step.
fn fine(text: &str) -> String {
    text.replace("step = 0.0078125", "step = 0.00390625")
}

/// The slicers (and a ray caster from inside) against the reference: under pre no further from
/// the pre reference than under post from the post reference, on the same scene and step.
/// (Their plane-aligned segments exceed the derived budget's halving estimate in 0.1 to 1 % of
/// the pixels on these scenes, post as well as pre: a limit of that estimate for slicing, so
/// the two are compared. So does a ray caster's sampling from inside the sharp scene, in 1.6 %
/// of the pixels, post as well: it passed the budget only while early termination at 0.99 added
/// 1 % to it.)
#[test]
fn the_slicers_and_a_caster_inside_render_pre_as_close_to_its_reference_as_post_to_its() {
    let ctx = context();
    let soft = SHARP.replace("[0.5, 1.0, 0.6, 0.1, 0.3]", "[0.5, 1.0, 0.6, 0.1, 0.08]");
    let shadowed = format!("{soft}\n[shading]\n[shadow]\nlight_dir = [1.0, -1.0, -0.5]\n");
    let ortho = soft.replace(
        "fov_y = 32.0",
        "projection = \"orthographic\"\northo_height = 1.6",
    );
    let rgba = CompareBounds::uniform(f64::INFINITY);
    for (name, text, method) in [
        ("slice3d", fine(&soft), Method::Slice3d),
        ("slice3d-ortho", fine(&ortho), Method::Slice3d),
        ("slice2d", fine(&soft), Method::Slice2d),
        ("halfangle", fine(&shadowed), Method::HalfAngle),
        (
            "raycast-inside",
            SHARP.replace("eye = [1.4, 0.9, 1.7]", "eye = [0.1, 0.05, 0.2]"),
            Method::Raycast,
        ),
    ] {
        let pre = scene(&text, method);
        let volume = pre.load_volume().expect("volume");
        let error = |classification: Classification| {
            let mut scene = pre.clone();
            scene.classification = classification;
            let gpu = render_scene(Some(&ctx), &scene, &volume)
                .expect("render")
                .image;
            compare(&gpu, &reference(&scene, classification), &rgba).expect("compare")
        };
        let (under_pre, under_post) = (error(Classification::Pre), error(Classification::Post));
        assert_no_further(name, ("pre", &under_pre), ("post", &under_post), (1.5, 1.5));
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// The reference of `scene` under `classification`.
fn reference(scene: &Scene, classification: Classification) -> dvr::output::FloatImage {
    let mut scene = scene.clone();
    scene.classification = classification;
    scene.render.method = Method::Reference;
    let volume = scene.load_volume().expect("volume");
    render_scene(None, &scene, &volume)
        .expect("reference")
        .image
}

#[test]
fn a_sharp_transfer_function_renders_differently_pre_and_post_a_constant_one_the_same() {
    let ctx = context();
    let sharp = scene(SHARP, Method::Raycast);
    let rgba = CompareBounds::uniform(f64::INFINITY);
    let pre = reference(&sharp, Classification::Pre);
    let post = reference(&sharp, Classification::Post);
    let apart = compare(&pre, &post, &rgba).expect("compare");
    println!("sharp: pre against post {}", apart.summary());
    // Pre blurs the peak over a voxel: far more than the budget a method is held to.
    assert!(
        apart.rmse > 0.02,
        "pre and post differ by {}",
        apart.summary()
    );
    let gpu_pre = render_scene(Some(&ctx), &sharp, &sharp.load_volume().expect("volume"))
        .expect("render")
        .image;
    let gpu_apart = compare(&gpu_pre, &post, &rgba).expect("compare");
    assert!(
        gpu_apart.rmse > 10.0 * compare(&gpu_pre, &pre, &rgba).expect("compare").rmse,
        "the GPU's pre is pre: {} from post",
        gpu_apart.summary()
    );
    // A constant colour and opacity: every voxel classifies alike, so pre is post exactly
    // (the reference) and within the table's and filtering's rounding on the GPU.
    let constant = SHARP.replace(
        "points = [[0.0, 0, 0, 0, 0.0], [0.45, 0.2, 0.3, 0.8, 0.0], [0.5, 1.0, 0.6, 0.1, 0.3], [0.55, 0.2, 0.3, 0.8, 0.0], [1.0, 0.3, 0.5, 1.0, 0.04]]",
        "points = [[0.0, 0.9, 0.5, 0.2, 0.02], [1.0, 0.9, 0.5, 0.2, 0.02]]",
    );
    assert_ne!(constant, SHARP);
    let flat = scene(&constant, Method::Raycast);
    let pre = reference(&flat, Classification::Pre);
    let post = reference(&flat, Classification::Post);
    let same = compare(&pre, &post, &rgba).expect("compare");
    assert!(same.max_abs < 1e-12, "reference: {}", same.summary());
    let volume = flat.load_volume().expect("volume");
    for method in [Method::Slice3d, Method::Slice2d, Method::Raycast] {
        let mut gpu = flat.clone();
        gpu.render.method = method;
        let pre = render_scene(Some(&ctx), &gpu, &volume).expect("pre").image;
        gpu.classification = Classification::Post;
        let post = render_scene(Some(&ctx), &gpu, &volume).expect("post").image;
        let same = compare(&pre, &post, &rgba).expect("compare");
        println!("constant, {method}: pre against post {}", same.summary());
        // The classified voxel's opacity in half floats (2^-11 relative) against the table's
        // depth in f32: well under one 8-bit step.
        assert!(same.max_abs < 1e-3, "{method}: {}", same.summary());
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

#[test]
fn pre_with_an_extremum_and_rgba8_with_bright_colours_are_refused() {
    for compositing in ["mip", "minip"] {
        let text = format!("{SHARP}\n").replace(
            "framebuffer = \"rgba32f\"",
            &format!("framebuffer = \"rgba32f\"\ncompositing = \"{compositing}\""),
        );
        let scene = scene(&text, Method::Raycast);
        let error = scene.pre_classification().expect_err("refused");
        assert!(error.to_string().contains("cannot composite"), "{error}");
        let volume = scene.load_volume().expect("volume");
        let mut options = reference_options(&scene, &volume);
        options.step = 0.05;
        let refused = dvr::reference::render_reference(
            &volume,
            &scene.transfer,
            &scene.camera,
            Compositing::Mip,
            &options,
        );
        assert!(
            refused.is_err(),
            "the reference refuses pre with {compositing}"
        );
    }
    let bright = SHARP
        .replace("[0.5, 1.0, 0.6, 0.1, 0.3]", "[0.5, 4.0, 0.6, 0.1, 0.3]")
        .replace(
            "classification = \"pre\"",
            "classification = \"pre\"\nclassified_format = \"rgba8\"",
        );
    let error = scene(&bright, Method::Raycast)
        .pre_classification()
        .expect_err("refused");
    assert!(error.to_string().contains("rgba8"), "{error}");
    let unknown = SHARP.replace(
        "classification = \"pre\"",
        "classification = \"pre\"\nclassified_format = \"rgb565\"",
    );
    let error = Scene::parse(&unknown, Path::new("."), Path::new("x.toml")).expect_err("refused");
    assert!(error.to_string().contains("rgb565"), "{error}");
}

#[path = "../examples/host.rs"]
#[allow(dead_code)]
mod host;

/// The example host changes the transfer function half-way, recorded into its frame: under
/// pre that must reclassify (and under pre-integration rebuild the table), so its last frame
/// matches `dvr render` of the scene (whose function it ends on), not of the one it started
/// with.
#[test]
fn a_transfer_change_in_a_hosts_frame_reclassifies() {
    let dir = scratch_dir("classification", "embedded");
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/embed.toml"),
    )
    .expect("embed.toml");
    let ctx = context();
    for (classification, method) in [
        ("pre", "slice3d"),
        ("pre", "raycast"),
        ("preintegrated", "raycast"),
    ] {
        let text = base
            .replace(
                "[transfer]",
                &format!("[transfer]\nclassification = \"{classification}\""),
            )
            .replace("method = \"slice3d\"", &format!("method = \"{method}\""));
        assert!(text.contains(&format!("classification = \"{classification}\"")));
        let path = dir.join(format!("{classification}-{method}.toml"));
        std::fs::write(&path, &text).expect("scene");
        let output = host::run(
            &path,
            &host::RunOptions {
                frames: 6,
                tf_every: None,
                ..Default::default()
            },
        )
        .expect("the example host renders");
        assert_eq!(output.validation_errors, 0);
        let scene = Scene::load(&path).expect("scene");
        let volume = scene.load_volume().expect("volume");
        let rendered = render_scene(Some(&ctx), &scene, &volume).expect("dvr render");
        let host = output.image();
        let comparison = compare(
            &host,
            &rendered.image,
            &CompareBounds::uniform(f64::INFINITY).without_alpha(),
        )
        .expect("compare");
        println!(
            "{classification}, {method}: host against dvr render {}",
            comparison.summary()
        );
        // Both round to 8 bits (as tests/embedding.rs); the first function's colours swap
        // red, green and blue, far over this.
        assert!(
            comparison.rmse < 1.5 / 255.0,
            "{method}: {}",
            comparison.summary()
        );
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// A thin shell: a smooth radial field through a transfer function with a narrow peak at
/// s = 0.5 (a hundredth of the range wide), where sampling at coarse steps misses the peak.
const SHELL: &str = r#"
[volume]
synthetic = "sphere"
size = [64, 64, 64]

[transfer]
points = [[0.0, 0, 0, 0, 0.0], [0.49, 1.0, 0.6, 0.2, 0.0], [0.5, 1.0, 0.6, 0.2, 0.6], [0.51, 0.2, 0.5, 1.0, 0.0], [1.0, 0, 0, 0, 0.0]]
classification = "preintegrated"

[camera]
eye = [1.2, 0.8, 1.9]
width = 48
height = 48

[render]
method = "raycast"
step = 0.03125
background = [0.05, 0.05, 0.1]
framebuffer = "rgba32f"
"#;

/// Pre-integration's point (Engel, Kraus and Ertl 2001): at a step of 1/32 of the box the
/// shell's peak falls between samples, so post misses most of it while the table integrates
/// every segment exactly; the error against the integral (the post reference at 1/1024) is
/// at least 4 times lower, for both ray casters and slice3d, under and over, perspective and
/// orthographic, emission and x-ray, shaded or not. At a fine
/// step both converge, and pre-integration is no further from the integral than post.
#[test]
fn preintegration_at_a_coarse_step_is_far_closer_to_the_integral_than_post() {
    let ctx = context();
    let rgba = CompareBounds::uniform(f64::INFINITY);
    let shaded = format!("{SHELL}\n[shading]\n");
    let over = SHELL.replace(
        "method = \"raycast\"",
        "method = \"raycast\"\ncompositing = \"over\"",
    );
    let ortho = SHELL.replace(
        "[camera]",
        "[camera]\nprojection = \"orthographic\"\northo_height = 1.4",
    );
    let xray = SHELL.replace(
        "method = \"raycast\"",
        "method = \"raycast\"\ncompositing = \"xray\"",
    );
    for (name, text, method, gain) in [
        ("raycast", SHELL.to_owned(), Method::Raycast, 4.0),
        ("multipass", SHELL.to_owned(), Method::RaycastMultipass, 4.0),
        ("slice3d", SHELL.to_owned(), Method::Slice3d, 4.0),
        ("slice3d-over", over.clone(), Method::Slice3d, 4.0),
        ("slice3d-ortho", ortho, Method::Slice3d, 4.0),
        ("slice2d", SHELL.to_owned(), Method::Slice2d, 4.0),
        ("raycast-xray", xray, Method::Raycast, 4.0),
        ("raycast-shaded", shaded, Method::Raycast, 4.0),
        (
            "raycast-fine",
            SHELL.replace("step = 0.03125", "step = 0.00390625"),
            Method::Raycast,
            0.0,
        ),
    ] {
        let preintegrated = scene(&text, method);
        let volume = preintegrated.load_volume().expect("volume");
        let mut integral = preintegrated.clone();
        integral.classification = Classification::Post;
        integral.render.method = Method::Reference;
        integral.render.sampling = dvr::model::Sampling::Step(1.0 / 1024.0);
        let exact = render_scene(None, &integral, &volume)
            .expect("reference")
            .image;
        let error = |classification: Classification| {
            let mut scene = preintegrated.clone();
            scene.classification = classification;
            let image = render_scene(Some(&ctx), &scene, &volume)
                .expect("render")
                .image;
            compare(&image, &exact, &rgba).expect("compare")
        };
        let (pre, post) = (
            error(Classification::PreIntegrated),
            error(Classification::Post),
        );
        println!(
            "{name}: preintegrated {} / post {} (ratio {:.1})",
            pre.summary(),
            post.summary(),
            post.rmse / pre.rmse
        );
        if gain > 0.0 {
            assert!(
                post.rmse >= gain * pre.rmse,
                "{name}: {} against {}",
                pre.summary(),
                post.summary()
            );
        } else {
            assert!(
                pre.rmse <= 1.5 * post.rmse + 1e-4,
                "{name}: {} against {}",
                pre.summary(),
                post.summary()
            );
        }
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

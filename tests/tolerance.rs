//! `render.tolerance` (docs/MODEL.md §8, docs/MODEL.md "The accuracy budget"): the settings a tolerance
//! chooses keep 99.9 % of the pixels within it against the reference, on every channel; keys
//! given beside it stay as given; a tolerance out of reach renders with the best step and says
//! so; the calibration cache returns the same choice, so the same image.

mod common;

use std::path::Path;

use common::{scratch_dir, with_context};
use dvr::headless::accuracy::tolerance::apply_tolerance;
use dvr::headless::accuracy::PASSING_FRACTION;
use dvr::headless::render_scene;
use dvr::model::{Method, Sampling};
use dvr::scene::{FramebufferFormat, Scene};
use dvr::testing::{compare, CompareBounds};

/// A Marschner-Lobb field with a soft ramp and a sharper peak, seen obliquely, without a step:
/// the tolerance chooses it.
const SCENE: &str = r#"
[volume]
synthetic = "marschner-lobb"
size = [32, 32, 32]

[transfer]
points = [[0.0, 0, 0, 0, 0.0], [0.3, 0.2, 0.3, 0.8, 0.01], [0.55, 1.0, 0.7, 0.2, 0.2], [0.7, 0.3, 0.5, 1.0, 0.05], [1.0, 1, 1, 1, 0.5]]

[camera]
eye = [1.3, 0.9, 1.8]
fov_y = 32.0
width = 64
height = 48

[render]
method = "raycast"
background = [0.1, 0.1, 0.15]
"#;

/// [`SCENE`] with `tolerance` and the extra `[render]` keys (a `method` replaces raycast).
fn scene(extra_render_keys: &str, tolerance: f64) -> Scene {
    let base = if extra_render_keys.contains("method") {
        SCENE.replace("method = \"raycast\"\n", "")
    } else {
        SCENE.to_owned()
    };
    let text = base.replace(
        "[render]\n",
        &format!("[render]\ntolerance = {tolerance}\n{extra_render_keys}\n"),
    );
    Scene::parse(&text, Path::new("."), Path::new("tolerance.toml")).expect("scene")
}

/// The pixels of `image` over `tolerance` on some channel against the reference of `scene`.
fn pixels_over(
    scene: &Scene,
    image: &dvr::output::FloatImage,
    volume: &dvr::volume::Volume,
    tolerance: f64,
) -> (usize, usize) {
    let mut reference_scene = scene.clone();
    reference_scene.render.method = Method::Reference;
    // Far finer than any step chosen: the integral, to well within the tolerances tested.
    reference_scene.render.sampling = Sampling::Step(1.0 / 2048.0);
    let reference = render_scene(None, &reference_scene, volume)
        .expect("reference")
        .image;
    let c = compare(image, &reference, &CompareBounds::uniform(tolerance)).expect("same size");
    println!("  against the reference: {}", c.summary());
    (c.failing, c.pixels)
}

#[test]
fn each_method_keeps_the_tolerance_it_is_given() {
    with_context(|ctx| {
        let cache = scratch_dir("tolerance", "cache");
        for method in [Method::Raycast, Method::Slice3d, Method::Slice2d] {
            for tolerance in [0.01, 0.003] {
                let mut scene = scene(&format!("method = \"{method}\""), tolerance);
                let volume = scene.load_volume().expect("volume");
                let choice = apply_tolerance(Some(ctx), &mut scene, &volume, Some(&cache))
                    .expect("choose")
                    .expect("a tolerance");
                println!("{method} {}", choice.summary());
                assert!(
                    choice.reached,
                    "{method} at {tolerance}: {}",
                    choice.summary()
                );
                let step = choice.step.as_ref().expect("the step is chosen");
                assert_eq!(scene.render.sampling, Sampling::Step(step.step));
                assert!(choice.framebuffer.is_some() && choice.estimated_error <= tolerance);
                assert_eq!(
                    choice.early_termination.is_some(),
                    method == Method::Raycast,
                    "only ray casters terminate"
                );
                let rendered = render_scene(Some(ctx), &scene, &volume).expect("render");
                let (over, pixels) = pixels_over(&scene, &rendered.image, &volume, tolerance);
                let allowed = ((1.0 - PASSING_FRACTION) * pixels as f64).floor() as usize;
                assert!(
                    over <= allowed,
                    "{method} at tolerance {tolerance}: {over} of {pixels} pixels over it ({})",
                    choice.summary()
                );
            }
        }
    });
}

#[test]
fn a_looser_tolerance_chooses_a_coarser_step_and_keys_given_beside_it_win() {
    with_context(|ctx| {
        let cache = scratch_dir("tolerance", "given");
        let step_of = |tolerance: f64| {
            let mut s = scene("", tolerance);
            let volume = s.load_volume().expect("volume");
            let choice = apply_tolerance(Some(ctx), &mut s, &volume, Some(&cache))
                .expect("choose")
                .expect("a tolerance");
            choice.step.expect("chosen").step
        };
        let (loose, tight) = (step_of(0.02), step_of(0.002));
        assert!(loose > tight, "0.02 chose {loose}, 0.002 chose {tight}");
        let mut given = scene(
            "step = 0.01\nframebuffer = \"rgba16f\"\nearly_termination = 0.9",
            0.002,
        );
        let volume = given.load_volume().expect("volume");
        let choice = apply_tolerance(Some(ctx), &mut given, &volume, Some(&cache))
            .expect("choose")
            .expect("a tolerance");
        assert_eq!(choice.step, None);
        assert_eq!(choice.framebuffer, None);
        assert_eq!(choice.early_termination, None);
        assert_eq!(given.render.sampling, Sampling::Step(0.01));
        assert_eq!(given.render.framebuffer, FramebufferFormat::Rgba16F);
        assert_eq!(given.render.early_termination, 0.9);
        // What termination at 0.9 may drop is counted, so the choice says it misses.
        assert!(choice.estimated_error >= 0.1 * 0.9, "{}", choice.summary());
        assert!(!choice.reached && choice.summary().contains("NOT within"));
        // A ray caster with shadows renders half-angle slicing: no termination to choose, and
        // its hundreds of blends rule out the half-float framebuffer at this tolerance.
        let text = SCENE.replace("[render]\n", "[render]\ntolerance = 0.002\nstep = 0.01\n")
            + "\n[shadow]\nlight_dir = [-1.0, -1.0, -1.0]\n";
        let mut shadowed =
            Scene::parse(&text, Path::new("."), Path::new("shadowed.toml")).expect("scene");
        let choice = apply_tolerance(Some(ctx), &mut shadowed, &volume, Some(&cache))
            .expect("choose")
            .expect("a tolerance");
        assert_eq!(choice.early_termination, None, "{}", choice.summary());
        assert_eq!(choice.empty_space_skipping, None);
        assert_eq!(choice.framebuffer, Some("rgba32f"));
    });
}

#[test]
fn an_unreachable_tolerance_renders_the_best_step_and_the_cache_repeats_the_choice() {
    with_context(|ctx| {
        let cache = scratch_dir("tolerance", "unreachable");
        let choose = || {
            let mut s = scene("", 1e-7);
            let volume = s.load_volume().expect("volume");
            let choice = apply_tolerance(Some(ctx), &mut s, &volume, Some(&cache))
                .expect("choose")
                .expect("a tolerance");
            (s, volume, choice)
        };
        let (first_scene, volume, first) = choose();
        assert!(!first.reached, "{}", first.summary());
        assert!(first.summary().contains("NOT within"));
        // What the command line warns of: the tolerance not reached (the cache is written).
        let warnings = first.warnings();
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        assert!(warnings[0].starts_with("render.tolerance 0.0000001 is not reached"));
        let step = first.step.as_ref().expect("chosen");
        assert!(!step.cached);
        assert!(step.sampling_error > 1e-7 && step.sampling_error.is_finite());
        let (second_scene, _, second) = choose();
        let cached = second.step.as_ref().expect("chosen");
        assert!(cached.cached, "the second choice comes from the cache");
        assert_eq!(
            (cached.step, cached.sampling_error),
            (step.step, step.sampling_error)
        );
        assert_eq!(first_scene.render, second_scene.render);
        let a = render_scene(Some(ctx), &first_scene, &volume)
            .expect("render")
            .image;
        let b = render_scene(Some(ctx), &second_scene, &volume)
            .expect("render")
            .image;
        assert_eq!(a, b, "a cached choice renders the same image");
        // A cache file that is not ours is a miss, not an error.
        for entry in std::fs::read_dir(&cache).expect("cache dir") {
            std::fs::write(entry.expect("entry").path(), "not toml [").expect("overwrite");
        }
        let (_, _, third) = choose();
        assert!(!third.step.expect("chosen").cached);
    });
}

#[test]
fn the_reference_chooses_nothing_and_a_bad_tolerance_is_refused() {
    let mut reference = scene("method = \"reference\"", 0.01);
    let volume = reference.load_volume().expect("volume");
    let before = reference.render.clone();
    let choice = apply_tolerance(None, &mut reference, &volume, None)
        .expect("nothing to do")
        .expect("a tolerance");
    assert!(choice.reached && choice.step.is_none());
    assert_eq!(choice.warnings(), Vec::<String>::new());
    assert_eq!(reference.render, before);
    for bad in ["0", "-0.01", "nan", "inf"] {
        let text = SCENE.replace("[render]\n", &format!("[render]\ntolerance = {bad}\n"));
        let error = Scene::parse(&text, Path::new("."), Path::new("t.toml"))
            .expect_err("refused")
            .to_string();
        assert!(
            error.contains("render.tolerance must be a positive, finite error"),
            "{bad}: {error}"
        );
    }
}

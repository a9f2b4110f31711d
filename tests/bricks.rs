//! Bricked volumes at level 0 (docs/MODEL.md, "Bricks and levels"): every method that renders
//! one through the page table draws the image it draws from a single 3D image, whatever the
//! brick size, with the eye outside, inside a brick and at a brick corner, rays grazing brick
//! faces, shaded with gradients on the fly and precomputed, pre-classified, pre-integrated,
//! skipping empty bricks; the one that cannot (slice2d) refuses in one line.
//!
//! The bound: both images take the same samples of the same voxels at the same fractional
//! positions up to f32 rounding of the coordinates, so the methods' own error cancels. What
//! may differ is the weights a device's filtering unit quantizes (its sub-texel bits; lavapipe
//! filters 8-bit volumes in 8-bit fixed point): each image is at most the device's allowance
//! from the exact integral of the same samples, so the two at most twice it apart, and the
//! framebuffer rounds (RGBA16F, 2^-11 relative, under 1e-3 on values up to 1). Where the two
//! coordinates straddle a weight step the sample moves by one step: a few pixels
//! ([`FLIPPED_PIXELS`]), each within [`flip_bound`]. A seam (a brick read from the wrong
//! voxels) moves whole rows of pixels by far more.

mod common;

use common::{output_dir, with_context};
use dvr::headless::accuracy::budget::device_allowance;
use dvr::headless::{reference_options, render_scene};
use dvr::model::{Classification, Method};
use dvr::output::FloatImage;
use dvr::scene::Scene;
use dvr::testing::{check_images_within, CompareBounds, FailBudget};
use dvr::vulkan::{Context, Role};

/// What two renders of the same samples may differ by beyond the device's allowance: the
/// framebuffer's rounding.
const FRAMEBUFFER_ROUNDING: f64 = 2e-3;

/// The share of pixels where a weight step may fall between the two coordinates: a position
/// rounded to f32 in a pool of under 2^8 texels a side moves by up to 2^-16 texel, so a
/// sub-texel step of 2^-8 lies between the two with a chance of about 2^-7 per axis and
/// sample, and a ray's samples mostly change by far less than the framebuffer's rounding
/// (the volume's differences are smooth): half a percent of the pixels.
const FLIPPED_PIXELS: f64 = 0.005;

/// The most any pixel may move with flipped weights: eight sub-texel steps of the full range
/// (one step of a sample's three weights, each of a neighbour difference up to the range, and
/// the transfer function's slope under 3 on these scenes), never below 0.03.
fn flip_bound(ctx: &Context) -> f64 {
    let bits = ctx.limits().sub_texel_precision_bits;
    (8.0 / f64::from(1u32 << bits.min(16))).max(0.03)
}

/// A Marschner-Lobb volume of `size` voxels (its last bricks partly owned where a side is not
/// a multiple of the brick size), 64x64, the given camera, render and extra tables.
fn scene_text(size: [u32; 3], camera: &str, render: &str, extra: &str) -> String {
    let [x, y, z] = size;
    format!(
        r#"
[volume]
synthetic = "marschner-lobb"
size = [{x}, {y}, {z}]
[transfer]
points = [[0.0, 0,0,0, 0.0], [0.35, 0.2,0.4,1.0, 0.0], [0.5, 1.0,0.5,0.2, 0.6], [0.8, 1,1,1, 0.9]]
[camera]
width = 64
height = 64
{camera}
[render]
framebuffer = "rgba16f"
{render}
{extra}
"#
    )
}

fn parse(text: &str) -> Scene {
    let here = std::path::Path::new(".");
    Scene::parse(text, here, &here.join("bricks.toml")).expect("scene")
}

/// The box-space point at voxel-centre position `p` of a volume of `dims` with half-extent
/// `half` (docs/MODEL.md §1: texture coordinate (p + 0.5) / n).
fn box_point(p: [f64; 3], dims: [u32; 3], half: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|a| ((p[a] + 0.5) / f64::from(dims[a]) - 0.5) * 2.0 * half[a])
}

/// Renders `text` from one image and as bricks of each of `sizes`, and holds each bricked
/// image to the single one within twice the device's allowance and the framebuffer's
/// rounding. Returns the bricked renders' resource reports' brick-grid bytes.
fn assert_bricks_match(ctx: &Context, name: &str, text: &str, sizes: &[u32]) -> Vec<u64> {
    let mut single_scene = parse(text);
    single_scene.bricks = dvr::model::Bricking::Never;
    let volume = single_scene.load_volume().expect("volume");
    let single = render_scene(Some(ctx), &single_scene, &volume).expect("single image");
    assert!(
        !uses(&single, Role::BrickPool),
        "{name}: the single image made a pool"
    );
    let allowance = allowance(ctx, &single_scene, &volume);
    let mut grids = Vec::new();
    for &size in sizes {
        let mut scene = single_scene.clone();
        scene.bricks = dvr::model::Bricking::Always;
        scene.brick_size = dvr::volume::bricks::BrickSize::new(size).expect("brick size");
        let bricked = render_scene(Some(ctx), &scene, &volume).expect("bricked");
        assert!(uses(&bricked, Role::BrickPool), "{name}: no pool was made");
        assert!(
            !uses(&bricked, Role::Volume),
            "{name}: a bricked render also uploaded the single image"
        );
        let case = format!("bricks-{name}-{size}");
        assert_same_samples(ctx, &case, (&bricked.image, &single.image), &allowance, 0.0);
        grids.push(bytes_of(&bricked, Role::BrickGrid));
    }
    grids
}

/// Holds `actual` to `expected`, two renders of the same samples: within the framebuffer's
/// rounding (and `more`) beyond `allowance` on all but [`FLIPPED_PIXELS`], and within
/// [`flip_bound`] (and `more`) everywhere.
fn assert_same_samples(
    ctx: &Context,
    case: &str,
    (actual, expected): (&FloatImage, &FloatImage),
    allowance: &FloatImage,
    more: f64,
) {
    let bounds = CompareBounds {
        threshold: [FRAMEBUFFER_ROUNDING + more; 4],
        failing: FailBudget::Fraction(FLIPPED_PIXELS),
        rmse: None,
        alpha: true,
    };
    let anywhere = CompareBounds {
        threshold: [flip_bound(ctx) + more; 4],
        failing: FailBudget::Count(0),
        ..bounds
    };
    for (check, bounds, allowance) in [
        ("", &bounds, Some(allowance)),
        ("-anywhere", &anywhere, None),
    ] {
        let case = format!("{case}{check}");
        match check_images_within(&case, actual, expected, bounds, allowance, &output_dir()) {
            Ok(comparison) => println!("{case}: {comparison:?}"),
            Err(error) => panic!("{error}"),
        }
    }
}

/// Twice the device's allowance for the scene's method of sampling (docs: the module's bound).
fn allowance(ctx: &Context, scene: &Scene, volume: &dvr::volume::Volume) -> FloatImage {
    let mut reference = scene.clone();
    reference.render.method = Method::Reference;
    let mut options = reference_options(&reference, volume);
    if scene.classification == Classification::Pre {
        options.pre_classified = Some(Some(scene.classified_format));
    }
    let exact = render_scene(None, &reference, volume)
        .expect("reference")
        .image;
    let precomputed = scene
        .shading
        .as_ref()
        .is_some_and(|s| s.gradients == dvr::model::Gradients::Precomputed);
    let mut allowance = device_allowance(
        ctx,
        (volume, &scene.transfer, &scene.camera),
        scene.render.compositing,
        (&options, &exact),
        precomputed,
    )
    .expect("allowance");
    for v in allowance.pixels.iter_mut().flatten() {
        *v *= 2.0;
    }
    allowance
}

fn bytes_of(rendered: &dvr::headless::Rendered, role: Role) -> u64 {
    let report = rendered.resources.as_ref().expect("a GPU render reports");
    report
        .resources
        .iter()
        .filter(|e| e.role == role)
        .map(|e| e.bytes)
        .sum()
}

fn uses(rendered: &dvr::headless::Rendered, role: Role) -> bool {
    bytes_of(rendered, role) > 0
}

const OUTSIDE: &str = "eye = [1.3, 0.9, 1.7]\nfov_y = 40.0";

#[test]
fn raycast_bricks_of_8_to_64_match_the_single_image() {
    with_context(|ctx| {
        // 41x37x29: bricks of 8 leave partial last bricks on every axis; 64 is one brick.
        let text = scene_text([41, 37, 29], OUTSIDE, "method = \"raycast\"", "");
        assert_bricks_match(ctx, "raycast", &text, &[8, 16, 64]);
    });
}

#[test]
fn shaded_rays_match_from_inside_a_brick_and_at_its_corner() {
    with_context(|ctx| {
        let dims = [32, 32, 32];
        let half = [1.0; 3];
        let inside = |at| {
            let [x, y, z] = box_point(at, dims, half);
            format!("eye = [{x}, {y}, {z}]\ntarget = [0.9, 0.2, -0.6]\nfov_y = 70.0")
        };
        // From outside too: samples within half a voxel of the faces, where the single image's
        // gradient volume is held at its edge voxels' gradients.
        for (label, camera) in [
            ("inside", inside([11.3, 13.6, 9.2])),
            ("corner", inside([8.0, 16.0, 8.0])),
            ("outside", OUTSIDE.to_owned()),
        ] {
            for (gradients, sizes) in [("on-the-fly", &[8u32, 16][..]), ("precomputed", &[8][..])] {
                let shading = format!(
                    "[shading]\nambient = 0.2\ndiffuse = 0.7\nspecular = 0.3\nshininess = 20.0\ngradients = \"{gradients}\""
                );
                let text = scene_text(dims, &camera, "method = \"raycast\"", &shading);
                assert_bricks_match(ctx, &format!("shaded-{gradients}-{label}"), &text, sizes);
            }
        }
    });
}

#[test]
fn rays_grazing_brick_faces_match() {
    with_context(|ctx| {
        // Orthographic along x with the box filling the image and the target half a pixel off:
        // pixel centres at t = j / 64 on y and z, a brick of 8 switching at t = (16k + 1) / 64,
        // so rows and columns 1, 17, 33, 49 run along brick faces, shaded.
        let half_pixel = 1.0 / 64.0;
        let camera = format!(
            "eye = [3.0, {half_pixel}, {half_pixel}]\ntarget = [0.0, {half_pixel}, {half_pixel}]\nprojection = \"orthographic\"\northo_height = 2.0"
        );
        let shading = "[shading]\nambient = 0.3\ndiffuse = 0.7\nspecular = 0.0\nshininess = 1.0";
        let text = scene_text([32, 32, 32], &camera, "method = \"raycast\"", shading);
        assert_bricks_match(ctx, "grazing", &text, &[8]);
    });
}

#[test]
fn classification_and_extrema_match_through_the_pool() {
    with_context(|ctx| {
        for (label, tables, render) in [
            ("pre", "classification = \"pre\"", "method = \"raycast\""),
            (
                "preintegrated",
                "classification = \"preintegrated\"",
                "method = \"raycast\"",
            ),
            ("mip", "", "method = \"raycast\"\ncompositing = \"mip\""),
        ] {
            let mut text = scene_text([41, 37, 29], OUTSIDE, render, "");
            text = text.replace("[camera]", &format!("{tables}\n[camera]"));
            assert_bricks_match(ctx, label, &text, &[8]);
        }
    });
}

#[test]
fn skipping_goes_by_cells_of_8_inside_the_bricks() {
    with_context(|ctx| {
        let render = "method = \"raycast\"\nempty_space_skipping = true";
        let text = scene_text([41, 37, 29], OUTSIDE, render, "");
        let grids = assert_bricks_match(ctx, "skipping", &text, &[8, 16]);
        // Cells of 8 whatever the brick size, 6x5x4 of them, 32 bytes each with the opacity
        // bins' 1 KiB: an eighth of the single image's grid of 4-voxel cells (11x10x8).
        assert_eq!(grids, [120 * 32 + 1024; 2], "brick grid bytes");
    });
}

#[test]
fn every_slicer_and_the_multipass_caster_sample_through_the_pool() {
    with_context(|ctx| {
        let shadow = "[shadow]\nlight_dir = [-0.3, -1.0, -0.2]\nlight_resolution = [64, 64]";
        for (label, render, extra) in [
            ("multipass", "method = \"raycast-multipass\"", ""),
            ("slice3d", "method = \"slice3d\"", ""),
            (
                "slice3d-mip",
                "method = \"slice3d\"\ncompositing = \"mip\"",
                "",
            ),
            ("halfangle", "method = \"halfangle\"", shadow),
        ] {
            let text = scene_text([41, 37, 29], OUTSIDE, render, extra);
            assert_bricks_match(ctx, label, &text, &[8]);
        }
    });
}

#[test]
fn slice2d_refuses_a_bricked_volume_in_one_line() {
    with_context(|ctx| {
        let text = scene_text([24, 24, 24], OUTSIDE, "method = \"slice2d\"", "")
            .replace("[volume]", "[volume]\nbricks = true");
        let scene = parse(&text);
        let volume = scene.load_volume().expect("volume");
        let Err(error) = render_scene(Some(ctx), &scene, &volume) else {
            panic!("slice2d rendered a bricked volume");
        };
        let error = error.to_string();
        assert!(
            error.contains("slice2d cannot render a bricked volume") && !error.contains('\n'),
            "{error}"
        );
    });
}

#[test]
fn brick_keys_are_checked_and_auto_keeps_a_small_volume_whole() {
    for (value, says) in [
        (
            "brick_size = 12",
            "volume.brick_size 12 must be a power of two from 8 to 256",
        ),
        (
            "brick_size = 512",
            "volume.brick_size 512 must be a power of two from 8 to 256",
        ),
        (
            "bricks = \"yes\"",
            "volume.bricks `yes` must be \"auto\", true or false",
        ),
    ] {
        let text = scene_text([24, 24, 24], OUTSIDE, "", "")
            .replace("[volume]", &format!("[volume]\n{value}"));
        let here = std::path::Path::new(".");
        let error = Scene::parse(&text, here, &here.join("bricks.toml"))
            .expect_err("refused")
            .to_string();
        assert!(error.contains(says), "{value}: {error}");
    }
    let scene = parse(
        &scene_text([24, 24, 24], OUTSIDE, "", "")
            .replace("[volume]", "[volume]\nbricks = \"auto\"\nbrick_size = 16"),
    );
    assert_eq!(scene.bricks, dvr::model::Bricking::Auto);
    assert_eq!(scene.brick_size.voxels(), 16);
    with_context(|ctx| {
        let volume = scene.load_volume().expect("volume");
        let rendered = render_scene(Some(ctx), &scene, &volume).expect("render");
        assert!(!uses(&rendered, Role::BrickPool) && uses(&rendered, Role::Volume));
    });
}

#[test]
fn a_volume_past_the_largest_3d_image_renders_as_bricks() {
    with_context(|ctx| {
        // Longer than the device's largest 3D image along x, 6x6 across, seen end on.
        let largest = ctx.limits().max_image_dimension3_d;
        let long = largest + 40;
        let camera = "eye = [1.4, 0.0, 0.0]\ntarget = [0.0, 0.0, 0.0]\nfov_y = 0.5";
        let just_fits = scene_text([largest - 40, 6, 6], camera, "method = \"raycast\"", "");
        assert_bricks_match(ctx, "just-fits", &just_fits, &[32]);
        let text = scene_text([long, 6, 6], camera, "method = \"raycast\"", "");
        let mut scene = parse(&text);
        scene.bricks = dvr::model::Bricking::Never;
        let volume = scene.load_volume().expect("volume");
        let Err(refused) = render_scene(Some(ctx), &scene, &volume) else {
            panic!("a single image past maxImageDimension3D was made");
        };
        let refused = refused.to_string();
        assert!(refused.contains("volume.bricks = true"), "{refused}");
        scene.bricks = dvr::model::Bricking::Auto;
        let bricked = render_scene(Some(ctx), &scene, &volume).expect("bricked");
        assert!(uses(&bricked, Role::BrickPool));
        let mut reference = scene.clone();
        reference.render.method = Method::Reference;
        let expected = render_scene(None, &reference, &volume).expect("reference");
        common::assert_close_to_reference(
            ctx,
            "bricks-past-the-limit",
            (&bricked.image, &expected.image),
            (
                &volume,
                &scene.transfer,
                &scene.camera,
                scene.render.compositing,
            ),
            (&reference_options(&reference, &volume), false),
            // About three times what lavapipe measured (2.9e-3, RMSE 4.1e-4: the step's error
            // over a ray through 4136 voxels), as tests/raycast.rs bounds its cases; the
            // bricks' own share is held to the single image just below the limit first.
            &common::Bounds {
                threshold: 1e-2,
                max_failing_pixels: 0,
                rmse: 1.5e-3,
                alpha: true,
            },
        );
    });
}

/// `scene` with a memory budget on `ctx` that leaves its bricked pool about a third of the
/// bricks (and their staging) beside the rest of the scene.
fn budget_for_a_third(ctx: &Context, scene: &Scene, volume: &dvr::volume::Volume) -> u64 {
    use dvr::headless::footprint::scene_footprint;
    use dvr::transfer::texture::table_size_for;
    let size = scene.brick_size;
    let largest = ctx.limits().max_image_dimension3_d;
    let dims = volume.dims();
    let count = dvr::volume::bricks::BrickLayout::new(dims, size).levels()[0].count();
    let texel = dvr::volume::texture::TexelEncoding::of_volume(volume).bytes;
    let third = count / 3;
    let footprint = scene_footprint(
        scene,
        (dims, Some((size, largest, Some(third)))),
        texel,
        table_size_for(ctx),
    );
    footprint.total() + footprint.part(Role::BrickPool) + dvr::headless::POOL_RESERVE
}

/// Renders `text` bricked under a budget that holds a third of the bricks, and holds it to
/// the single image as [`assert_bricks_match`] does, the framebuffer's rounding once per pass.
fn assert_passes_match(ctx: &Context, name: &str, text: &str) -> dvr::headless::Rendered {
    // RGBA32F: `under` accumulated in RGBA16F rounds the front group's opacity, which then
    // scales the whole back group's composite rather than each of its samples (0.038 on
    // slice3d here; docs/MODEL.md, "Bricks and levels"). The ray casters in RGBA16F: below.
    let text = match name.ends_with("-rgba16f") {
        true => text.to_owned(),
        false => text.replace("framebuffer = \"rgba16f\"", "framebuffer = \"rgba32f\""),
    };
    let mut single_scene = parse(&text);
    single_scene.bricks = dvr::model::Bricking::Never;
    let volume = single_scene.load_volume().expect("volume");
    let single = render_scene(Some(ctx), &single_scene, &volume).expect("one pass");
    let allowance = allowance(ctx, &single_scene, &volume);
    let mut scene = single_scene.clone();
    scene.bricks = dvr::model::Bricking::Always;
    ctx.set_memory_budget(Some(budget_for_a_third(ctx, &scene, &volume)));
    let bricked = render_scene(Some(ctx), &scene, &volume);
    ctx.set_memory_budget(None);
    let bricked = bricked.expect("bricked in passes");
    let passes = bricked.bricks.expect("passes over groups of bricks");
    assert!(
        passes.passes > 1 && passes.slots < passes.bricks,
        "{name}: {passes:?}"
    );
    println!("{name}: {passes:?}");
    // Early termination stops a ray within 1/510 of its end in the pass of the front bricks;
    // the back bricks' pass, drawn first, knows nothing of it and adds what the single image
    // drops (at most that 1/510).
    let more = FRAMEBUFFER_ROUNDING * f64::from(passes.passes - 1) + 1.0 / 510.0;
    let case = format!("passes-{name}");
    assert_same_samples(
        ctx,
        &case,
        (&bricked.image, &single.image),
        &allowance,
        more,
    );
    bricked
}

#[test]
fn a_volume_larger_than_the_pool_renders_in_passes_back_to_front() {
    with_context(|ctx| {
        let dims = [48, 40, 36];
        let inside = {
            let [x, y, z] = box_point([20.3, 17.6, 15.2], dims, [1.0, 40.0 / 48.0, 36.0 / 48.0]);
            format!("eye = [{x}, {y}, {z}]\ntarget = [0.9, 0.2, -0.6]\nfov_y = 70.0")
        };
        let ortho = "eye = [1.5, 1.1, 2.0]\nprojection = \"orthographic\"\northo_height = 2.2";
        let shading = "[shading]\nambient = 0.2\ndiffuse = 0.7\nspecular = 0.3\nshininess = 20.0";
        let precomputed = format!("{shading}\ngradients = \"precomputed\"");
        for (label, camera, render, extra) in [
            ("raycast", OUTSIDE, "method = \"raycast\"", ""),
            ("raycast-rgba16f", OUTSIDE, "method = \"raycast\"", ""),
            (
                "raycast-inside-shaded",
                inside.as_str(),
                "method = \"raycast\"",
                shading,
            ),
            ("raycast-ortho", ortho, "method = \"raycast\"", ""),
            (
                "raycast-xray",
                OUTSIDE,
                "method = \"raycast\"\ncompositing = \"xray\"",
                "",
            ),
            ("multipass", OUTSIDE, "method = \"raycast-multipass\"", ""),
            ("slice3d-under", OUTSIDE, "method = \"slice3d\"", ""),
            (
                "slice3d-over",
                ortho,
                "method = \"slice3d\"\ncompositing = \"over\"",
                "",
            ),
        ] {
            let text = scene_text(dims, camera, render, extra)
                .replace("[volume]", "[volume]\nbrick_size = 8");
            assert_passes_match(ctx, label, &text);
        }
        let text = scene_text(dims, ortho, "method = \"raycast\"", &precomputed)
            .replace("[volume]", "[volume]\nbrick_size = 8");
        assert_passes_match(ctx, "raycast-ortho-precomputed", &text);
        let pre = scene_text(dims, OUTSIDE, "method = \"raycast\"", "")
            .replace("[volume]", "[volume]\nbrick_size = 8")
            .replace("[camera]", "classification = \"pre\"\n[camera]");
        assert_passes_match(ctx, "raycast-pre", &pre);
    });
}

#[test]
fn what_passes_cannot_draw_yet_and_a_budget_below_a_few_bricks_are_one_line() {
    with_context(|ctx| {
        let dims = [48, 40, 36];
        for (render, extra, says) in [
            (
                "method = \"raycast\"\ncompositing = \"mip\"",
                "",
                "compositing = \"mip\"",
            ),
            (
                "method = \"raycast\"",
                "classification = \"preintegrated\"",
                "preintegrated",
            ),
            (
                "method = \"halfangle\"",
                "[shadow]\nlight_dir = [-0.3, -1.0, -0.2]",
                "halfangle's shadows",
            ),
        ] {
            let mut text = scene_text(dims, OUTSIDE, render, "")
                .replace("[volume]", "[volume]\nbrick_size = 8\nbricks = true");
            if extra.starts_with("classification") {
                text = text.replace("[camera]", &format!("{extra}\n[camera]"));
            } else {
                text.push_str(extra);
            }
            let scene = parse(&text);
            let volume = scene.load_volume().expect("volume");
            ctx.set_memory_budget(Some(budget_for_a_third(ctx, &scene, &volume)));
            let result = render_scene(Some(ctx), &scene, &volume);
            ctx.set_memory_budget(None);
            let Err(error) = result else {
                panic!("{says}: rendered in passes");
            };
            let error = error.to_string();
            assert!(
                error.contains(says)
                    && error.contains("DVR_MEMORY_BUDGET")
                    && !error.contains('\n'),
                "{error}"
            );
        }
        let text = scene_text(dims, OUTSIDE, "method = \"raycast\"", "")
            .replace("[volume]", "[volume]\nbrick_size = 8\nbricks = true");
        let scene = parse(&text);
        let volume = scene.load_volume().expect("volume");
        // A budget that leaves a couple of slots.
        let tight = budget_for_a_third(ctx, &scene, &volume) / 2;
        ctx.set_memory_budget(Some(tight / 20));
        let result = dvr::headless::load_volume_for(&scene, Some(ctx));
        let rendered = render_scene(Some(ctx), &scene, &volume);
        ctx.set_memory_budget(None);
        for outcome in [result.map(|_| ()), rendered.map(|_| ())] {
            let error = outcome.expect_err("refused").to_string();
            assert!(
                error.contains("memory budget") && !error.contains('\n'),
                "{error}"
            );
        }
    });
}

#[test]
fn a_fixed_level_of_detail_renders_that_level_of_the_pyramid() {
    for (value, says) in [
        (
            "lod = -1",
            "render.lod -1 must be \"auto\" or a level from 0",
        ),
        (
            "lod = \"coarse\"",
            "render.lod `coarse` must be \"auto\" or a level from 0",
        ),
        (
            "lod_scale = 0.0",
            "render.lod_scale 0 must be a positive number of pixels",
        ),
    ] {
        let text = scene_text([24, 24, 24], OUTSIDE, value, "");
        let here = std::path::Path::new(".");
        let error = Scene::parse(&text, here, &here.join("bricks.toml"))
            .expect_err("refused")
            .to_string();
        assert!(error.contains(says), "{value}: {error}");
    }
    with_context(|ctx| {
        let text = scene_text([41, 37, 29], OUTSIDE, "method = \"raycast\"\nlod = 2", "");
        let scene = parse(&text);
        assert_eq!(scene.render.lod, dvr::model::Lod::Level(2));
        let volume = scene.load_volume().expect("volume");
        let level = dvr::volume::bricks::downsample(
            &dvr::volume::bricks::downsample(&volume).expect("level 1"),
        )
        .expect("level 2");
        assert_eq!(level.dims(), [11, 10, 8]);
        let mut whole = scene.clone();
        whole.render.lod = dvr::model::Lod::Auto;
        let expected = render_scene(Some(ctx), &whole, &level).expect("level 2 given");
        let rendered = render_scene(Some(ctx), &scene, &volume).expect("render.lod = 2");
        assert_eq!(
            rendered.image.pixels, expected.image.pixels,
            "the same samples"
        );
        // Each level further from the full-resolution integral than the one before.
        let mut reference = whole.clone();
        reference.render.method = Method::Reference;
        let exact = render_scene(None, &reference, &volume)
            .expect("reference")
            .image;
        let errors: Vec<f64> = (0..3)
            .map(|l| {
                let mut at = whole.clone();
                at.render.lod = dvr::model::Lod::Level(l);
                let image = render_scene(Some(ctx), &at, &volume).expect("level").image;
                let bounds = CompareBounds {
                    threshold: [1.0; 4],
                    failing: FailBudget::Count(0),
                    rmse: None,
                    alpha: true,
                };
                dvr::testing::compare(&image, &exact, &bounds)
                    .expect("sizes")
                    .rmse
            })
            .collect();
        println!("lod rmse against the reference: {errors:?}");
        assert!(errors[0] < errors[1] && errors[1] < errors[2], "{errors:?}");
        let mut past = whole.clone();
        past.render.lod = dvr::model::Lod::Level(9);
        let Err(error) = render_scene(Some(ctx), &past, &volume) else {
            panic!("a level past the last rendered");
        };
        assert!(
            error
                .to_string()
                .contains("render.lod 9: this volume's levels are 0 to 6"),
            "{error}"
        );
    });
}

//! Object-aligned 2D slicing (`method = "slice2d"`, docs/MODEL.md §4): against the CPU
//! reference within the derived error budget (axis-aligned and oblique, perspective and
//! orthographic, camera inside, every compositing mode and classification, steps finer and
//! coarser than the voxels); the stack each view direction draws; the three stacks' memory;
//! what the opacity correction changes; classified stacks following the transfer function.

mod common;

use std::path::Path;

use common::{assert_no_further, context, output_dir, setup, SPHERE_SCENE};
use dvr::camera::Camera;
use dvr::headless::offscreen::render_frame;
use dvr::headless::{reference_options, render_scene};
use dvr::model::{ClassifiedFormat, Compositing, Method, Sampling};
use dvr::output::FloatImage;
use dvr::reference::render_reference;
use dvr::render::slicing::{stack_axis, Slice2d, SliceOptions};
use dvr::render::{Classify, FrameSettings, Renderer};
use dvr::scene::Scene;
use dvr::target::{RenderTarget, TargetFormat};
use dvr::testing::{check_against_reference, compare, CompareBounds};
use dvr::transfer::TransferFunction;
use dvr::volume::synthetic::{generate, Synthetic};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::Context;

fn slice2d_scene(text: &str) -> Scene {
    let mut scene = Scene::parse(text, Path::new("."), Path::new("slice2d.toml")).expect("scene");
    scene.render.method = Method::Slice2d;
    scene
}

/// The sphere scene with `from` replaced by `to` in its text.
fn variant(from: &str, to: &str) -> Scene {
    assert!(SPHERE_SCENE.contains(from), "{from}");
    slice2d_scene(&SPHERE_SCENE.replace(from, to))
}

const EYE: &str = "eye = [1.2, 0.8, 1.9]";

/// Where the derived budget's halving estimate says little of plane-aligned samples (an
/// extremum's, which depends on where the samples fall; pre-integration's, whose error is the
/// scalar's departure from linear), slice2d is held to slice3d's error on the same scene at
/// the spacing of slice2d's central ray; a
/// constant volume, to f32 rounding of the path lengths.
#[test]
fn slice2d_is_as_close_to_the_reference_as_slice3d_and_exact_on_a_constant_volume() {
    let ctx = context();
    let any = CompareBounds::uniform(f64::INFINITY);
    let preintegrated = {
        let mut scene = variant("step = 0.0078125", "step = 0.03125");
        scene.classification = dvr::model::Classification::PreIntegrated;
        scene
    };
    for (name, scene) in [
        (
            "mip",
            variant("compositing = \"under\"", "compositing = \"mip\""),
        ),
        ("preintegrated", preintegrated),
    ] {
        let volume = scene.load_volume().expect("volume");
        let reference = render_reference(
            &volume,
            &scene.transfer,
            &scene.camera,
            scene.render.compositing,
            &reference_options(&scene, &volume),
        )
        .expect("reference");
        let error = |method: Method, step: f64| {
            let mut scene = scene.clone();
            scene.render.method = method;
            scene.render.sampling = Sampling::Step(step);
            let image = render_scene(Some(&ctx), &scene, &volume)
                .expect("render")
                .image;
            compare(&image, &reference, &any).expect("compare")
        };
        // slice2d's samples lie step / cos apart along a ray at angle acos(cos) to the axis:
        // slice3d at its central ray's spacing. The corner rays' spacing is up to 1.3 times
        // the central one's here, so a second-order error up to 1.7 times: the largest
        // difference is bounded by 1.5 x 1.7 of slice3d's.
        let step = scene.render.sampling.step(volume.half_extent());
        let forward = scene.camera.frame().forward;
        let cosine = forward[stack_axis(forward)].abs();
        let (slice2d, slice3d) = (
            error(Method::Slice2d, step),
            error(Method::Slice3d, step / cosine),
        );
        assert_no_further(
            name,
            ("slice2d", &slice2d),
            ("slice3d", &slice3d),
            (1.5, 2.5),
        );
    }
    // The sphere's transfer function at s = 1: 0.3 an opacity unit.
    let uniform = variant("synthetic = \"sphere\"", "synthetic = \"uniform\"");
    let volume = uniform.load_volume().expect("volume");
    let reference = render_reference(
        &volume,
        &uniform.transfer,
        &uniform.camera,
        Compositing::Under,
        &reference_options(&uniform, &volume),
    )
    .expect("reference");
    let image = render_scene(Some(&ctx), &uniform, &volume)
        .expect("render")
        .image;
    // 16 f32 rounding steps of the farthest path end (3 box units) in optical depth.
    let kappa = -(1.0f64 - 0.3).ln() / uniform.transfer.opacity_unit();
    let bound = 16.0 * f64::from(f32::EPSILON) * 3.0 * kappa;
    let exact = compare(&image, &reference, &CompareBounds::uniform(bound)).expect("compare");
    println!("uniform: {} (bound {bound:.2e})", exact.summary());
    assert_eq!(exact.failing, 0, "uniform: {}", exact.summary());
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

#[test]
fn slice2d_matches_the_reference_within_its_budget() {
    let ctx = context();
    let ortho = |eye: &str| {
        variant(
            EYE,
            &format!("{eye}\nprojection = \"orthographic\"\northo_height = 1.8"),
        )
    };
    let turned = |degrees: f64| {
        let mut scene = slice2d_scene(SPHERE_SCENE);
        scene.camera = scene.camera.orbited(degrees);
        scene
    };
    let cases = vec![
        ("oblique", slice2d_scene(SPHERE_SCENE)),
        ("axis", variant(EYE, "eye = [0.0, 0.0, 2.2]")),
        ("ortho-oblique", ortho(EYE)),
        (
            "ortho-axis",
            ortho("eye = [0.0, 2.2, 0.0]\nup = [0.0, 0.0, 1.0]"),
        ),
        ("inside", variant(EYE, "eye = [0.1, 0.05, 0.2]")),
        (
            "over",
            variant("compositing = \"under\"", "compositing = \"over\""),
        ),
        (
            "minip",
            variant("compositing = \"under\"", "compositing = \"minip\""),
        ),
        (
            "xray",
            variant("compositing = \"under\"", "compositing = \"xray\""),
        ),
        // The scene's step is a quarter of the voxel spacing (planes between the slices);
        // here every other slice. (At the voxel spacing itself every sample lies on a kink of
        // trilinear interpolation, and the midpoint rule's error there adds up coherently:
        // 2.5 times that of a step 1 % off it, docs/ACCURACY.md.)
        ("coarse", variant("step = 0.0078125", "step = 0.0625")),
        (
            "pre",
            variant("[camera]", "classification = \"pre\"\n[camera]"),
        ),
        (
            "pre-rgba8",
            variant(
                "[camera]",
                "classification = \"pre\"\nclassified_format = \"rgba8\"\n[camera]",
            ),
        ),
        ("shaded", variant("[render]", "[shading]\n[render]")),
        (
            "shaded-precomputed",
            variant(
                "[render]",
                "[shading]\ngradients = \"precomputed\"\n[render]",
            ),
        ),
        ("azimuth-44.9", turned(44.9)),
        ("azimuth-45.1", turned(45.1)),
    ];
    let mut failures = Vec::new();
    for (name, scene) in cases {
        let name = format!("slice2d-{name}");
        let volume = scene.load_volume().expect("volume");
        match check_against_reference(&ctx, &scene, &volume, &name, &output_dir()) {
            Ok(check) => println!("{name}: {}", check.comparison.summary()),
            Err(e) => failures.push(format!("{name}: {e}")),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

fn sphere_tf() -> TransferFunction {
    slice2d_scene(SPHERE_SCENE).transfer
}

fn sphere() -> Volume {
    generate(Synthetic::Sphere, [32, 32, 32]).expect("volume")
}

/// A slicer of the sphere for `camera`'s image, rendered at `camera` with the sphere scene's
/// step; `correction` as [`Slice2d::set_correction`].
fn render(ctx: &Context, slicer_of: (&mut Slice2d, &RenderTarget), camera: &Camera) -> FloatImage {
    let (slicer, target) = slicer_of;
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        slicer
            .prepare(0, &FrameSettings::new(camera, Sampling::Step(1.0 / 128.0)))
            .expect("prepare")
    };
    // SAFETY: the slicer's textures and target outlive the wait inside.
    unsafe {
        render_frame(
            ctx,
            slicer,
            target,
            slice2d_scene(SPHERE_SCENE).render.background,
        )
    }
    .expect("frame")
    .image
}

fn slicer(
    ctx: &Context,
    s: &common::Setup,
    camera: &Camera,
    classify: Classify,
) -> (Slice2d, RenderTarget) {
    let format = TargetFormat::Rgba32F;
    let target = RenderTarget::new(ctx, camera.width, camera.height, format).expect("target");
    let slicer = Slice2d::new(
        ctx,
        (&s.texture, &s.table),
        SliceOptions {
            compositing: Compositing::Under,
            framebuffer: format,
            shading: None,
            classify,
        },
        &target.desc(),
    )
    .expect("slicer");
    (slicer, target)
}

/// The stack nearest the view direction draws; at exactly 45° between two axes, the lower.
#[test]
fn the_stack_follows_the_view_and_ties_go_to_the_lower_axis() {
    let ctx = context();
    let s = setup(&ctx, sphere(), &sphere_tf());
    let on_z = Camera {
        eye: glam::DVec3::new(0.0, 0.0, 2.2),
        width: 16,
        height: 16,
        ..slice2d_scene(SPHERE_SCENE).camera
    };
    let (mut slicer, _target) = slicer(&ctx, &s, &on_z, Classify::Post);
    for (degrees, axis) in [
        (0.0, 2),
        (44.9, 2),
        (45.0, 0),
        (45.1, 0),
        (90.0, 0),
        (135.0, 0),
    ] {
        let camera = on_z.orbited(degrees);
        // SAFETY: every earlier frame of this renderer was submitted and waited for.
        unsafe {
            slicer
                .prepare(0, &FrameSettings::new(&camera, Sampling::Step(1.0 / 32.0)))
                .expect("prepare")
        };
        let plan = slicer.plan(0).expect("plan");
        assert_eq!(plan.axis, axis, "azimuth {degrees}: {plan:?}");
        // The sphere's 32 slices across the box, one plane each at its voxel spacing.
        assert_eq!((plan.slices.count, plan.layer_step), (32, 1.0), "{plan:?}");
    }
    let looking_down = Camera {
        eye: glam::DVec3::new(0.3, 2.0, 0.2),
        up: glam::DVec3::Z,
        ..on_z
    };
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        slicer
            .prepare(
                0,
                &FrameSettings::new(&looking_down, Sampling::Step(1.0 / 128.0)),
            )
            .expect("prepare")
    };
    let plan = slicer.plan(0).expect("plan");
    assert_eq!(
        (plan.axis, plan.slices.count, plan.layer_step),
        (1, 128, 0.25)
    );
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        // Every second slice: the planes on layers 0, 2, 4, .. (half a voxel back from the slab
        // centres, which lie between slices), and one more beyond the box, whose slab holds the
        // half voxel at the far end that the others, moved back, no longer cover.
        slicer
            .prepare(
                0,
                &FrameSettings::new(&looking_down, Sampling::Step(1.0 / 16.0)),
            )
            .expect("prepare")
    };
    let plan = slicer.plan(0).expect("plan");
    assert_eq!(
        (plan.slices.count, plan.layer_step, plan.shift),
        (17, 2.0, -1.0 / 64.0)
    );
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// Three copies: the stacks cost three times the volume (or the classified volume).
#[test]
fn the_three_stacks_cost_three_times_the_volume() {
    let ctx = context();
    let dims = [12, 7, 5];
    let count = dims.iter().product::<u32>() as usize;
    let camera = Camera {
        width: 8,
        height: 8,
        ..slice2d_scene(SPHERE_SCENE).camera
    };
    for data in [
        VoxelData::U8(vec![7; count]),
        VoxelData::U16(vec![700; count]),
        VoxelData::F32(vec![0.5; count]),
    ] {
        let name = data.type_name();
        let volume = Volume::new(dims, [1.0; 3], data)
            .and_then(|v| v.with_window([0.0, 1000.0]))
            .expect("volume");
        let s = setup(&ctx, volume, &sphere_tf());
        let (slicer, _target) = slicer(&ctx, &s, &camera, Classify::Post);
        assert_eq!(
            slicer.stacks().gpu_bytes(),
            3 * s.texture.gpu_bytes(),
            "{name}"
        );
    }
    let s = setup(&ctx, sphere(), &sphere_tf());
    for format in [ClassifiedFormat::Rgba16f, ClassifiedFormat::Rgba8] {
        let (slicer, _target) = slicer(&ctx, &s, &camera, Classify::Pre(format));
        assert_eq!(
            slicer.stacks().gpu_bytes(),
            3 * 32 * 32 * 32 * format.bytes(),
            "{format:?}"
        );
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// Without the correction every sample stands for the slice spacing: the same image where
/// rays run along the axis (orthographic, axis-aligned), too transparent and far off the
/// reference where they cross the slices obliquely.
#[test]
fn the_opacity_correction_matters_only_off_the_axis() {
    let ctx = context();
    let s = setup(&ctx, sphere(), &sphere_tf());
    let base = slice2d_scene(&SPHERE_SCENE.replace(
        EYE,
        "eye = [0.0, 0.0, 2.2]\nprojection = \"orthographic\"\northo_height = 1.6",
    ));
    let along = base.camera;
    let (mut slicer, target) = slicer(&ctx, &s, &along, Classify::Post);
    let pair = |slicer: &mut Slice2d, camera: &Camera| {
        slicer.set_correction(true);
        let corrected = render(&ctx, (slicer, &target), camera);
        slicer.set_correction(false);
        let uncorrected = render(&ctx, (slicer, &target), camera);
        (corrected, uncorrected)
    };
    let exact = CompareBounds::uniform(0.0);
    let (corrected, uncorrected) = pair(&mut slicer, &along);
    let same = compare(&uncorrected, &corrected, &exact).expect("compare");
    assert!(same.within(&exact), "along the axis: {}", same.summary());

    let oblique = along.orbited(35.0);
    let (corrected, uncorrected) = pair(&mut slicer, &oblique);
    let mut scene = base.clone();
    scene.camera = oblique;
    let volume = sphere();
    let reference = render_reference(
        &volume,
        &scene.transfer,
        &oblique,
        Compositing::Under,
        &reference_options(&scene, &volume),
    )
    .expect("reference");
    // Pixels off by more than 1 %: a silhouette pixel or two whose ray grazes the box's
    // edge corrected; most of the volume's uncorrected.
    let percent = CompareBounds::uniform(0.01);
    let with = compare(&corrected, &reference, &percent).expect("compare");
    let without = compare(&uncorrected, &reference, &percent).expect("compare");
    println!(
        "35°: corrected {} / uncorrected {}",
        with.summary(),
        without.summary()
    );
    // cos 35° = 0.82: 18 % of every sample's optical depth is lost uncorrected.
    assert!(
        with.failing * 20 < without.failing,
        "{} / {}",
        with.summary(),
        without.summary()
    );
    let coverage = |image: &FloatImage| image.pixels.iter().map(|p| f64::from(p[3])).sum::<f64>();
    assert!(coverage(&uncorrected) < coverage(&corrected));
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// Under pre, the stacks hold classified voxels: a transfer-function change reclassifies and
/// refills them, giving what a slicer built for the new function gives.
#[test]
fn classified_stacks_follow_the_transfer_function() {
    let ctx = context();
    let before = sphere_tf();
    let after = TransferFunction::from_rows(
        &[
            [0.0, 0.1, 0.2, 0.9, 0.0],
            [0.6, 0.9, 0.9, 0.2, 0.2],
            [1.0, 1.0, 0.3, 0.3, 0.5],
        ],
        before.opacity_unit(),
    )
    .expect("tf");
    let camera = Camera {
        width: 32,
        height: 32,
        ..slice2d_scene(SPHERE_SCENE).camera
    };
    let pre = Classify::Pre(ClassifiedFormat::Rgba16f);
    let mut changed = setup(&ctx, sphere(), &before);
    let (mut slicer_changed, target) = slicer(&ctx, &changed, &camera, pre);
    let first = render(&ctx, (&mut slicer_changed, &target), &camera);
    changed.table.update(&ctx, &after).expect("update");
    // SAFETY: the slicer's volume and table are alive; this thread alone submits.
    unsafe { slicer_changed.transfer_changed() }.expect("reclassify");
    let refilled = render(&ctx, (&mut slicer_changed, &target), &camera);
    let fresh = setup(&ctx, sphere(), &after);
    let (mut slicer_fresh, fresh_target) = slicer(&ctx, &fresh, &camera, pre);
    let expected = render(&ctx, (&mut slicer_fresh, &fresh_target), &camera);
    let exact = CompareBounds::uniform(0.0);
    let same = compare(&refilled, &expected, &exact).expect("compare");
    assert!(same.within(&exact), "{}", same.summary());
    let moved = compare(&first, &expected, &exact).expect("compare");
    assert!(
        moved.max_abs > 0.05,
        "the change shows: {}",
        moved.summary()
    );
    drop((slicer_changed, slicer_fresh));
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// `render_scene` with `method = "slice2d"` renders with slice2d, without a warning.
#[test]
fn scenes_render_with_slice2d_itself() {
    let ctx = context();
    let scene = slice2d_scene(SPHERE_SCENE);
    let rendered =
        render_scene(Some(&ctx), &scene, &scene.load_volume().expect("volume")).expect("render");
    assert_eq!(rendered.method, Method::Slice2d);
    assert!(rendered.warnings.is_empty(), "{:?}", rendered.warnings);
}

//! What a scene builds on the device (issue 16): the resource report's roles and footprints for
//! a plain scene, a shaded one with precomputed gradients, a shadowed one, a skipping ray
//! caster, a pre-classified one, object-aligned and pre-integrated slicing; nothing built that
//! the scene does not use; everything freed with the renderer; the estimate made before
//! anything is allocated within 10 % of what is built; and the memory budget refusing, with a
//! typed error that says what is needed and what is available, before allocating.

mod common;

use std::collections::BTreeSet;

use common::with_context;
use dvr::headless::footprint::scene_footprint;
use dvr::headless::scene_renderer::SceneRenderer;
use dvr::scene::Scene;
use dvr::transfer::texture::table_size_for;
use dvr::vulkan::{ResourceReport, Role};
use dvr::Error;

const SIDE: u32 = 24;
const WIDTH: u32 = 40;
const HEIGHT: u32 = 32;

/// The sphere of `SIDE`³ at `WIDTH`x`HEIGHT`, step 0.02 in rgba16f, with `render` keys and
/// whole `tables`.
fn scene(render: &str, tables: &str) -> Scene {
    let render = format!("step = 0.02\nframebuffer = \"rgba16f\"\n{render}");
    common::sphere_scene(SIDE, [WIDTH, HEIGHT], &render, tables)
}

/// Builds and renders `scene`; returns what was held meanwhile.
fn built(ctx: &dvr::vulkan::Context, scene: &Scene) -> ResourceReport {
    let (volume, _) = dvr::headless::load_volume_for(scene, Some(ctx)).expect("volume");
    let mut renderer = SceneRenderer::new(ctx, scene, &volume).expect("renderer");
    renderer.render(&scene.camera).expect("frame");
    let report = ctx.resources();
    drop(renderer);
    let left = ctx.resources();
    assert!(
        left.resources.is_empty() && left.pipelines.is_empty(),
        "the renderer left {left:?}"
    );
    report
}

const VOXELS: u64 = (SIDE * SIDE * SIDE) as u64;
const PIXELS: u64 = (WIDTH * HEIGHT) as u64;

/// Roles every GPU scene holds: the volume (f32 for a synthetic one), the transfer table, the
/// target, per-frame uniforms, and the one-texel placeholders of unused bindings.
fn always() -> Vec<Role> {
    vec![
        Role::Volume,
        Role::TransferTable,
        Role::Target,
        Role::Uniforms,
        Role::Placeholder,
    ]
}

/// `bytes` of a role at least the texels it holds, and at most 10 % (and 64 KiB of
/// alignment) more: a device may pad an allocation, never shrink it.
fn assert_footprint(report: &ResourceReport, role: Role, texels_bytes: u64) {
    let bytes = report.bytes_of(role);
    assert!(
        bytes >= texels_bytes && bytes <= texels_bytes + texels_bytes / 10 + 65536,
        "{}: {bytes} bytes for {texels_bytes} bytes of texels",
        role.name()
    );
}

fn assert_roles(name: &str, report: &ResourceReport, extra: &[Role]) {
    let expected: BTreeSet<Role> = always().into_iter().chain(extra.iter().copied()).collect();
    assert_eq!(report.roles(), expected, "{name}: {report:#?}");
    println!(
        "{name}: {} bytes in {:?}; pipelines {:?}",
        report.total_bytes(),
        report.roles().iter().map(|r| r.name()).collect::<Vec<_>>(),
        report.pipelines
    );
}

/// The estimate made before allocating is within 10 % of what was built, plus 128 KiB: the
/// small buffers it leaves out (uniforms, placeholders) and the devices' padding of small
/// images (lavapipe's 24³ R32F image takes 72 KiB for 54 KiB of texels).
fn assert_estimate(ctx: &dvr::vulkan::Context, name: &str, scene: &Scene, report: &ResourceReport) {
    let estimate = scene_footprint(scene, ([SIDE; 3], None), 4, table_size_for(ctx)).total();
    let built = report.total_bytes();
    assert!(
        estimate.abs_diff(built) <= built / 10 + 131072,
        "{name}: estimated {estimate} bytes, built {built}"
    );
}

#[test]
fn each_scene_builds_what_it_uses_and_nothing_else() {
    with_context(|ctx| {
        let cases: Vec<(&str, Scene, Vec<Role>)> = vec![
            (
                "plain slice3d under",
                scene("method = \"slice3d\"", ""),
                vec![Role::IntermediateTarget],
            ),
            (
                "plain slice3d over",
                scene("method = \"slice3d\"\ncompositing = \"over\"", ""),
                vec![Role::IntermediateTarget],
            ),
            (
                "shaded, precomputed gradients",
                scene(
                    "method = \"slice3d\"",
                    "[shading]\ngradients = \"precomputed\"",
                ),
                vec![Role::IntermediateTarget, Role::GradientVolume],
            ),
            (
                "shaded on the fly",
                scene(
                    "method = \"raycast\"\nempty_space_skipping = false",
                    "[shading]",
                ),
                vec![Role::StepTable],
            ),
            (
                "shadowed",
                scene(
                    "method = \"slice3d\"",
                    "[shadow]\nlight_dir = [-1.0, -1.0, -1.0]",
                ),
                vec![Role::IntermediateTarget, Role::LightBuffer],
            ),
            (
                "skipping ray caster",
                scene("method = \"raycast\"\nempty_space_skipping = true", ""),
                vec![Role::StepTable, Role::BrickGrid],
            ),
            (
                "ray caster without skipping",
                scene("method = \"raycast\"\nempty_space_skipping = false", ""),
                vec![Role::StepTable],
            ),
            (
                "pre-classified",
                scene("method = \"raycast\"\nempty_space_skipping = false", ""),
                vec![Role::ClassifiedVolume],
            ),
            (
                "slice2d",
                scene("method = \"slice2d\"\ncompositing = \"over\"", ""),
                vec![Role::SliceStacks, Role::IntermediateTarget],
            ),
            (
                "pre-integrated slice3d",
                scene("method = \"slice3d\"", ""),
                vec![Role::IntermediateTarget, Role::PreintegrationTable],
            ),
        ];
        for (name, mut scene, extra) in cases {
            match name {
                "pre-classified" => scene.classification = dvr::model::Classification::Pre,
                "pre-integrated slice3d" => {
                    scene.classification = dvr::model::Classification::PreIntegrated
                }
                _ => {}
            }
            let report = built(ctx, &scene);
            assert_roles(name, &report, &extra);
            assert_footprint(&report, Role::Volume, VOXELS * 4);
            let target = report
                .resources
                .iter()
                .find(|r| r.role == Role::Target)
                .expect("target");
            assert_eq!(target.extent, vec![u64::from(WIDTH), u64::from(HEIGHT), 1]);
            assert_footprint(&report, Role::Target, PIXELS * 8);
            for role in &extra {
                match role {
                    Role::GradientVolume => assert_footprint(&report, *role, VOXELS * 8),
                    Role::ClassifiedVolume => assert_footprint(&report, *role, VOXELS * 8),
                    Role::LightBuffer => assert_footprint(&report, *role, PIXELS * 8),
                    Role::SliceStacks => assert_footprint(&report, *role, 3 * VOXELS * 4),
                    _ => {}
                }
            }
            assert_estimate(ctx, name, &scene, &report);
        }
    });
}

/// `render.json`'s shape: `{"resources": [{"name", "kind", "format", "extent", "bytes"}],
/// "pipelines", "total_bytes"}`, a buffer's format null and its extent its length.
#[test]
fn the_report_is_json_of_one_vocabulary() {
    with_context(|ctx| {
        let report = built(
            ctx,
            &scene(
                "method = \"raycast\"",
                "[shading]\ngradients = \"precomputed\"",
            ),
        );
        let json = report.to_json();
        let names: BTreeSet<&str> = Role::ALL.iter().map(|r| r.name()).collect();
        let resources = json["resources"].as_array().expect("resources");
        let mut total = 0;
        for r in resources {
            assert!(names.contains(r["name"].as_str().unwrap()), "{r}");
            let bytes = r["bytes"].as_u64().unwrap();
            total += bytes;
            match r["kind"].as_str().unwrap() {
                "image" => assert!(r["format"].is_string(), "{r}"),
                "buffer" => {
                    assert!(r["format"].is_null(), "{r}");
                    assert_eq!(r["extent"].as_array().unwrap().len(), 1, "{r}");
                }
                other => panic!("kind {other}"),
            }
        }
        assert_eq!(json["total_bytes"].as_u64(), Some(total));
        let pipelines = json["pipelines"].as_array().expect("pipelines");
        assert!(
            pipelines
                .iter()
                .any(|p| p.as_str().unwrap().contains("gradient/gradient.comp")),
            "{pipelines:?}"
        );
    });
}

/// A memory budget below the scene's estimate refuses it before anything is read or
/// allocated; one between the volume and the whole scene refuses the allocation that does not
/// fit, and what was made is freed.
#[test]
fn a_memory_budget_refuses_what_does_not_fit() {
    with_context(|ctx| {
        let scene = scene(
            "method = \"slice3d\"",
            "[shading]\ngradients = \"precomputed\"",
        );
        let estimate = scene_footprint(&scene, ([SIDE; 3], None), 4, table_size_for(ctx));
        ctx.set_memory_budget(Some(estimate.total() / 2));
        match dvr::headless::load_volume_for(&scene, Some(ctx)) {
            Err(Error::OutOfMemoryBudget {
                needed,
                available,
                cap,
                what,
            }) => {
                assert_eq!(needed, estimate.total());
                assert_eq!(available, estimate.total() / 2);
                assert_eq!(cap, Some(estimate.total() / 2));
                assert!(what.contains("gradient_volume"), "{what}");
                println!(
                    "refused: {}",
                    Error::OutOfMemoryBudget {
                        what,
                        needed,
                        available,
                        cap
                    }
                );
            }
            other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
        }
        assert!(ctx.resources().resources.is_empty());
        // Room for the volume and its table, not for the gradients.
        ctx.set_memory_budget(None);
        let (volume, _) = dvr::headless::load_volume_for(&scene, Some(ctx)).expect("volume");
        ctx.set_memory_budget(Some(estimate.total() - VOXELS * 4));
        match SceneRenderer::new(ctx, &scene, &volume) {
            Err(Error::OutOfMemoryBudget { what, .. }) => println!("refused: {what}"),
            other => panic!("expected a refusal, got {:?}", other.map(|_| ())),
        }
        assert!(
            ctx.resources().resources.is_empty(),
            "{:?}",
            ctx.resources()
        );
        ctx.set_memory_budget(None);
    });
}

/// A 512³ u16 volume (256 MiB) and a 1024x1024x512 u8 one (512 MiB), as raw files with
/// sidecars (sparse: nothing written), are refused from their headers under a 128 MiB
/// budget; the first renders under 1 GiB.
#[test]
fn large_volumes_render_or_are_refused_cleanly() {
    let dir = common::scratch_dir("report", "large");
    let volumes = [
        ("u16", [512u32, 512, 512], 2u64),
        ("u8", [1024, 1024, 512], 1),
    ];
    with_context(|ctx| {
        for (dtype, dims, bytes) in volumes {
            let name = format!("large-{dtype}");
            let raw = dir.join(format!("{name}.raw"));
            let voxels: u64 = dims.iter().map(|&n| u64::from(n)).product();
            std::fs::File::create(&raw)
                .and_then(|f| f.set_len(voxels * bytes))
                .expect("sparse raw");
            std::fs::write(
                dir.join(format!("{name}.json")),
                format!(r#"{{"dims": {dims:?}, "dtype": "{dtype}"}}"#),
            )
            .expect("sidecar");
            let text = format!(
                r#"
[volume]
path = "{name}.raw"
window = [0.0, 1.0]
[transfer]
points = [[0.0, 1,1,1, 0.1], [1.0, 1,1,1, 0.1]]
[camera]
width = 16
height = 16
[render]
method = "slice3d"
step = 0.1
"#
            );
            let scene = Scene::parse(&text, &dir, &dir.join("large.toml")).expect("scene");
            ctx.set_memory_budget(Some(128 << 20));
            let refused = dvr::headless::load_volume_for(&scene, Some(ctx));
            match &refused {
                Err(e @ Error::OutOfMemoryBudget { needed, .. }) => {
                    assert!(*needed >= voxels * bytes, "{e}");
                    println!("{dtype}: {e}");
                }
                other => panic!(
                    "{dtype}: expected a refusal, got {:?}",
                    other.as_ref().map(|_| ())
                ),
            }
            ctx.set_memory_budget(None);
            if dtype == "u16" {
                ctx.set_memory_budget(Some(1 << 30));
                let (volume, _) =
                    dvr::headless::load_volume_for(&scene, Some(ctx)).expect("volume");
                let mut renderer = SceneRenderer::new(ctx, &scene, &volume).expect("renderer");
                renderer.render(&scene.camera).expect("frame");
                let report = ctx.resources();
                assert_footprint(&report, Role::Volume, voxels * bytes);
                drop(renderer);
                ctx.set_memory_budget(None);
            }
        }
    });
}

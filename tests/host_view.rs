//! A host's own matrices (docs/EMBEDDING.md): a right-handed look-at, glam's standard-depth
//! Vulkan perspective, and a model matrix that rotates, scales and moves the volume's box in
//! the host's world, with the host's opaque quads drawn against a standard depth buffer.
//! Seen through those matrices the box is seen exactly as a scene camera sees it, so every
//! method must match the CPU reference of that camera: the rays come off the clip matrix, and
//! opacity stays in box units whatever the model's scale.

mod common;

use common::{assert_images_close, context, sphere32_scene_text, Bounds};
use dvr::headless::offscreen::time_frame;
use dvr::headless::opaque_scene::{OpaqueScene, DEPTH_FORMAT};
use dvr::headless::render_scene;
use dvr::headless::scene_renderer::build_renderer;
use dvr::model::Method;
use dvr::render::{FrameSettings, TargetDesc};
use dvr::scene::Scene;
use dvr::target::RenderTarget;
use dvr::view::{DepthDirection, View};
use dvr::vulkan::Access;
use glam::dcamera::rh::{proj::directx, proj::vulkan, view::look_at_mat4};
use glam::{DMat4, DQuat, DVec3};
use std::path::Path;

/// The sphere with termination off, and two quads: one through it, one behind.
fn scene_text() -> String {
    sphere32_scene_text("eye = [0.9, 0.5, 1.7]\nfov_y = 36.0\nwidth = 48\nheight = 40")
        + r#"early_termination = 1.0

[[opaque]]
corners = [[-0.8, -0.2, 0.0], [0.8, -0.2, 0.0], [0.8, 0.2, 0.0], [-0.8, 0.2, 0.0]]
color = [0.1, 0.8, 0.2]

[[opaque]]
corners = [[-1.5, -1.5, -0.8], [1.5, -1.5, -0.8], [1.5, 1.5, -0.8], [-1.5, 1.5, -0.8]]
color = [0.8, 0.8, 0.8]
"#
}

#[test]
fn a_hosts_matrices_and_standard_depth_see_what_the_scene_camera_sees() {
    let ctx = context();
    let base = Scene::parse(&scene_text(), Path::new("."), Path::new("host.toml")).expect("scene");
    let volume = base.load_volume().expect("volume");
    let camera = base.camera;
    // The box placed in the host's world; the host's camera is the scene camera carried along.
    let model = DMat4::from_translation(DVec3::new(3.0, -1.0, 0.5))
        * DMat4::from_quat(DQuat::from_rotation_y(0.7) * DQuat::from_rotation_x(-0.3))
        * DMat4::from_scale(DVec3::splat(2.5));
    let world = |p: DVec3| model.transform_point3(p);
    let view = View {
        view: look_at_mat4(
            world(camera.eye),
            world(camera.target),
            model.transform_vector3(camera.up),
        ),
        projection: vulkan::perspective(
            camera_fov(&base).to_radians(),
            camera.aspect(),
            0.05,
            100.0,
        ),
        model,
        depth: DepthDirection::Standard,
    };
    let textures = common::setup(&ctx, volume.clone(), &base.transfer);
    // A host with a y-up projection (Direct3D's, depth in [0, 1]) draws with a negative
    // viewport height, which puts its geometry where the Vulkan projection and a standard
    // viewport put it (the quads below); it hands the renderers its y-up view, for a flipped
    // viewport. Handed over as it is, the volume is drawn mirrored against the quads.
    let y_up = View {
        projection: directx::perspective(
            camera_fov(&base).to_radians(),
            camera.aspect(),
            0.05,
            100.0,
        ),
        ..view
    };
    let cases = [
        (Method::Slice3d, view, true),
        (Method::Raycast, view, true),
        (Method::RaycastMultipass, view, true),
        (Method::Slice3d, y_up.for_flipped_viewport(), true),
        (Method::Raycast, y_up.for_flipped_viewport(), true),
        (Method::RaycastMultipass, y_up.for_flipped_viewport(), true),
        (Method::Raycast, y_up, false),
    ];
    for (case, (method, seen, matches)) in cases.into_iter().enumerate() {
        let mut scene = base.clone();
        scene.render.method = method;
        let target = RenderTarget::new(&ctx, camera.width, camera.height, scene.render.framebuffer)
            .expect("target");
        let desc = TargetDesc {
            depth_format: Some(DEPTH_FORMAT),
            ..target.desc()
        };
        let (mut renderer, _) =
            build_renderer(&ctx, &scene, (&textures.texture, &textures.table), &desc)
                .expect("renderer");
        let quads = OpaqueScene::new(
            &ctx,
            &scene.opaque,
            desc.color_format,
            desc.extent,
            DepthDirection::Standard,
        )
        .expect("quads");
        // SAFETY: every earlier frame of this renderer was submitted and waited for.
        unsafe {
            renderer
                .prepare(
                    0,
                    &FrameSettings {
                        view: seen,
                        ..FrameSettings::new(&camera, scene.render.sampling)
                    },
                )
                .expect("prepare")
        };
        let background = scene.render.background;
        // SAFETY: the textures, quads and target outlive the frame.
        unsafe {
            time_frame(&ctx, &target, |cmd, target, marks| {
                let target = quads.cmd_draw(cmd, target, background, view.clip_from_box());
                renderer.cmd_draw(cmd, 0, &target, marks)
            })
        }
        .expect("frame");
        let image = target
            .read_back(&ctx, Access::ColorAttachment)
            .expect("read back");
        let mut reference = scene.clone();
        reference.render.method = Method::Reference;
        let expected = render_scene(None, &reference, &volume).expect("reference");
        if !matches {
            let mirrored = common::measure(&image, &expected.image, &method_bounds());
            assert!(
                mirrored.failing > 100,
                "the unflipped y-up view is mirrored: {mirrored:?}"
            );
            continue;
        }
        assert_images_close(
            &format!("host-view-{method}-{case}"),
            &image,
            &expected.image,
            &method_bounds(),
        );
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// As tests/opaque.rs: the method's error on this sphere, and a few pixels on quad edges that
/// rasterisation may put on either side; a mirrored image is measured against them too.
fn method_bounds() -> Bounds {
    Bounds {
        threshold: 1e-3,
        max_failing_pixels: 6,
        rmse: 2.5e-4,
        alpha: true,
    }
}

fn camera_fov(scene: &Scene) -> f64 {
    match scene.camera.projection {
        dvr::camera::Projection::Perspective { fov_y } => fov_y,
        dvr::camera::Projection::Orthographic { .. } => unreachable!("a perspective scene"),
    }
}

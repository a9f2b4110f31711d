//! Opaque geometry (docs/MODEL.md §9) through every method: the headless host draws a scene's
//! `[[opaque]]` quads with a depth buffer, as an engine would, and the volume renderer reads
//! that depth through the embedding API. Each image must match the CPU reference, which stops
//! each ray at the nearest quad and puts its colour behind.

mod common;

use common::{assert_images_close, sphere32_scene_text, with_context, Bounds};
use dvr::headless::render_scene;
use dvr::model::{Compositing, Method};
use dvr::scene::Scene;
use std::path::Path;

/// Quads in front of the volume, through its centre, behind it, and one that cuts it at a slant.
const QUADS: [(&str, &str); 4] = [
    (
        "front",
        "corners = [[-0.35, -0.25, 0.9], [0.1, -0.25, 0.9], [0.1, 0.3, 0.9], [-0.35, 0.3, 0.9]]\ncolor = [0.9, 0.2, 0.1]",
    ),
    (
        "through",
        "corners = [[-0.8, -0.2, 0.0], [0.8, -0.2, 0.0], [0.8, 0.2, 0.0], [-0.8, 0.2, 0.0]]\ncolor = [0.1, 0.8, 0.2]",
    ),
    (
        "behind",
        "corners = [[-1.5, -1.5, -0.8], [1.5, -1.5, -0.8], [1.5, 1.5, -0.8], [-1.5, 1.5, -0.8]]\ncolor = [0.8, 0.8, 0.8]",
    ),
    (
        "slanted",
        "corners = [[-0.6, -0.6, -0.3], [0.6, -0.6, 0.3], [0.6, 0.6, 0.3], [-0.6, 0.6, -0.3]]\ncolor = [0.3, 0.3, 0.9]",
    ),
];

fn scene(quads: &[&str], method: Method, compositing: Compositing, extra: &str) -> Scene {
    let mut text =
        sphere32_scene_text("eye = [0.45, 0.35, 2.1]\nfov_y = 34.0\nwidth = 48\nheight = 48");
    for quad in quads {
        text.push_str(&format!("\n[[opaque]]\n{quad}\n"));
    }
    text.push_str(extra);
    let mut scene = Scene::parse(&text, Path::new("."), Path::new("opaque.toml")).expect("scene");
    scene.render.method = method;
    scene.render.compositing = compositing;
    // Exactness first: termination off, so only the method's own error remains.
    scene.render.early_termination = 1.0;
    scene
}

/// The methods and modes, with each one's bound against the reference: about three times its
/// error on the same sphere without quads (tests/slicing.rs, tests/raycast.rs,
/// tests/halfangle.rs), which the f32 unprojection of the host's depth (a relative 1e-6 of the
/// distance) does not change. A pixel whose centre lies within the
/// rasteriser's sub-pixel precision of a quad's edge may show the quad or not, so a few such
/// pixels may fail (Vulkan CTS style).
const CASES: [(Method, Compositing, f64, &str); 8] = [
    (Method::Slice3d, Compositing::Under, 1e-3, ""),
    (Method::Slice3d, Compositing::Over, 1e-3, ""),
    (Method::Slice3d, Compositing::Mip, 4e-3, ""),
    (Method::Slice3d, Compositing::XRay, 1e-3, ""),
    (Method::Raycast, Compositing::Under, 1e-3, ""),
    (Method::Raycast, Compositing::Mip, 4e-3, ""),
    (Method::RaycastMultipass, Compositing::Under, 1e-3, ""),
    (
        Method::HalfAngle,
        Compositing::Under,
        0.03,
        "[shadow]\nlight_dir = [-0.3, -1.0, -0.2]\nlight_resolution = [192, 192]\n",
    ),
];

#[test]
fn every_method_stops_at_the_hosts_opaque_quads_like_the_reference() {
    with_context(|ctx| {
        let mut sets: Vec<(String, Vec<&str>)> = QUADS
            .iter()
            .map(|(name, quad)| ((*name).to_owned(), vec![*quad]))
            .collect();
        sets.push(("all".to_owned(), QUADS.iter().map(|(_, q)| *q).collect()));
        for (method, compositing, threshold, extra) in CASES {
            for (name, quads) in &sets {
                let gpu_scene = scene(quads, method, compositing, extra);
                let volume = gpu_scene.load_volume().expect("volume");
                let mut reference = gpu_scene.clone();
                reference.render.method = Method::Reference;
                let expected = render_scene(None, &reference, &volume).expect("reference");
                let rendered = render_scene(Some(ctx), &gpu_scene, &volume).expect("render");
                assert_eq!(rendered.method, method);
                assert_images_close(
                    &format!("opaque-{name}-{method}-{compositing}"),
                    &rendered.image,
                    &expected.image,
                    &Bounds {
                        threshold,
                        max_failing_pixels: 6,
                        rmse: threshold / 4.0,
                        alpha: true,
                    },
                );
            }
        }
    });
}

/// Pixels where a quad is hit are opaque (alpha 1), where only the background is seen 0, and
/// a quad in front of the whole box hides the volume entirely.
#[test]
fn quads_cover_and_hide() {
    with_context(|ctx| {
        let wall = "corners = [[-2, -2, 1.2], [2, -2, 1.2], [2, 2, 1.2], [-2, 2, 1.2]]\ncolor = [0.25, 0.5, 0.75]";
        for method in [Method::Slice3d, Method::Raycast, Method::RaycastMultipass] {
            let scene = scene(&[wall], method, Compositing::Under, "");
            let volume = scene.load_volume().expect("volume");
            let image = render_scene(Some(ctx), &scene, &volume)
                .expect("render")
                .image;
            for pixel in &image.pixels {
                let expected = [0.25, 0.5, 0.75, 1.0];
                let worst = (0..4)
                    .map(|c| (pixel[c] - expected[c]).abs())
                    .fold(0.0f32, f32::max);
                assert!(worst < 1e-6, "{method}: {pixel:?}");
            }
        }
    });
}

//! The conventions docs/MODEL.md states, end to end through a scene file and every method:
//! a window with `lo = hi` is a threshold (`s = 1` where `v > lo`, else 0) and transfer-function
//! colours above 1 stay unclamped in float targets.

mod common;

use common::{assert_images_close, scratch_dir, with_context, Bounds};
use dvr::headless::render_scene;
use dvr::model::Method;
use dvr::output::FloatImage;
use dvr::scene::Scene;

const SIZE: u32 = 40;
const COLOUR: [f64; 3] = [3.0, 2.0, 0.5];
const OPACITY: f64 = 0.01;
const BACKGROUND: [f64; 3] = [0.1, 0.2, 0.3];

/// A 16³ u8 volume: 100 where `i < 8`, 200 elsewhere, seen along -z orthographically, so each
/// ray meets one `s` all the way through. With the window `[100, 100]` that `s` is 0 left of the
/// centre of voxel column 7 (box x = -1/32; voxels equal to `lo` stay 0) and 1 right of it.
fn scene_text() -> String {
    let [r, g, b] = COLOUR;
    format!(
        r#"
[volume]
path = "step.raw"
window = [100, 100]

[transfer]
points = [[0.0, {r}, {g}, {b}, 0.0], [1.0, {r}, {g}, {b}, {OPACITY}]]

[camera]
eye = [0.0, 0.0, 3.0]
projection = "orthographic"
ortho_height = 1.2
width = {SIZE}
height = {SIZE}

[render]
step = 0.00390625
background = {BACKGROUND:?}
framebuffer = "rgba32f"
"#
    )
}

/// The closed form: `c (1 - T) + T bg` with `T = (1 - a)^(L / unit)`, `L = 1`, where the ray
/// lies right of the step and inside the box; the background elsewhere.
fn expected() -> FloatImage {
    let transmittance = (1.0 - OPACITY).powf(256.0);
    let mut image = FloatImage::filled(SIZE, SIZE, [0.0; 4]);
    for py in 0..SIZE {
        for px in 0..SIZE {
            let pixel_x = |p: u32| (2.0 * (f64::from(p) + 0.5) / f64::from(SIZE) - 1.0) * 0.6;
            let (x, y) = (pixel_x(px), -pixel_x(py));
            let lit = x > -1.0 / 32.0 && x.abs() < 0.5 && y.abs() < 0.5;
            let t = if lit { transmittance } else { 1.0 };
            let value = |c: usize| {
                let emitted = if lit { COLOUR[c] * (1.0 - t) } else { 0.0 };
                (emitted + t * BACKGROUND[c]) as f32
            };
            image.pixels[(py * SIZE + px) as usize] =
                [value(0), value(1), value(2), (1.0 - t) as f32];
        }
    }
    image
}

#[test]
fn threshold_window_and_hdr_colours_match_the_closed_form_for_every_method() {
    let dir = scratch_dir("conventions", "threshold");
    let voxels: Vec<u8> = (0..16 * 16 * 16)
        .map(|index| if index % 16 < 8 { 100 } else { 200 })
        .collect();
    std::fs::write(dir.join("step.raw"), voxels).expect("raw");
    std::fs::write(
        dir.join("step.json"),
        r#"{"dims": [16, 16, 16], "dtype": "u8"}"#,
    )
    .expect("sidecar");
    let path = dir.join("scene.toml");
    std::fs::write(&path, scene_text()).expect("scene");
    let expected = expected();
    with_context(|ctx| {
        for method in [
            Method::Reference,
            Method::Slice3d,
            Method::Raycast,
            Method::RaycastMultipass,
        ] {
            let mut scene = Scene::load(&path).expect("scene");
            scene.render.method = method;
            let volume = scene.load_volume().expect("volume");
            let rendered = render_scene(Some(ctx), &scene, &volume).expect("render");
            // Each ray meets one constant `s`, which every method integrates exactly (slices
            // and ray segments tile the ray); what remains is f32 rounding of values up to 3.
            assert_images_close(
                &format!("threshold-hdr-{method}"),
                &rendered.image,
                &expected,
                &Bounds {
                    threshold: 1e-3,
                    max_failing_pixels: 0,
                    rmse: 2e-4,
                    alpha: true,
                },
            );
        }
    });
}

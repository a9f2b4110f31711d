//! The scene file's parser, validation and overrides.

use super::*;
use crate::camera::Projection;
use crate::transfer::DEFAULT_OPACITY_UNIT;

const CONTRACT_EXAMPLE: &str = r#"
[volume]
path = "head.nii.gz"
window = [0.0, 255.0]

[transfer]
points = [[0.0, 0,0,0, 0.0], [0.4, 1.0,0.8,0.6, 0.05], [1.0, 1,1,1, 0.5]]
opacity_unit = 0.00390625
classification = "post"

[camera]
eye = [0.0, 0.0, 2.5]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 30.0
width = 256
height = 256

[render]
method = "slice3d"
compositing = "under"
step = 0.00390625
background = [0.0, 0.0, 0.0]
framebuffer = "rgba16f"

[shading]
ambient = 0.3
diffuse = 0.7
specular = 0.2
shininess = 32.0

[shadow]
light_dir = [-1.0, -1.0, -1.0]
light_color = [1.0, 1.0, 1.0]
ambient = 0.2
"#;

const MINIMAL: &str = r#"
[volume]
synthetic = "sphere"
[transfer]
points = [[0.0, 1, 1, 1, 0.0], [1.0, 1, 1, 1, 0.1]]
"#;

fn parse(text: &str) -> Result<Scene> {
    Scene::parse(text, Path::new("/scenes"), Path::new("/scenes/test.toml"))
}

/// The message of a File error naming the test scene; anything else fails the test.
fn error_message(text: &str) -> String {
    match parse(text) {
        Err(Error::File { path, message }) => {
            assert_eq!(path, Path::new("/scenes/test.toml"));
            assert!(!message.contains('\n'), "multi-line message: {message}");
            message
        }
        other => panic!("expected a File error for\n{text}\ngot {other:?}"),
    }
}

#[test]
fn parses_the_spec_example() -> Result<()> {
    let scene = parse(CONTRACT_EXAMPLE)?;
    assert_eq!(
        scene.volume,
        VolumeSource::File(PathBuf::from("/scenes/head.nii.gz"))
    );
    assert_eq!(scene.window, Some([0.0, 255.0]));
    assert_eq!(scene.transfer.points().len(), 3);
    assert_eq!(scene.transfer.points()[1].rgba, [1.0, 0.8, 0.6, 0.05]);
    assert_eq!(scene.transfer.opacity_unit(), 1.0 / 256.0);
    assert_eq!(scene.classification, Classification::Post);
    assert_eq!(scene.camera.eye, DVec3::new(0.0, 0.0, 2.5));
    assert_eq!(
        scene.camera.projection,
        Projection::Perspective { fov_y: 30.0 }
    );
    assert_eq!((scene.camera.width, scene.camera.height), (256, 256));
    assert_eq!(scene.render.method, Method::Slice3d);
    assert_eq!(scene.render.compositing, Compositing::Under);
    assert_eq!(scene.render.sampling, Sampling::Step(1.0 / 256.0));
    assert_eq!(scene.render.framebuffer, FramebufferFormat::Rgba16F);
    // Without a light of its own, shading takes the [shadow] table's.
    assert_eq!(
        scene.shading,
        Some(Shading {
            light_dir: Some([-1.0; 3]),
            ..Shading::default()
        })
    );
    assert_eq!(
        scene.shadow,
        Some(Shadow {
            light_dir: [-1.0; 3],
            light_color: [1.0; 3],
            ambient: 0.2,
            light_resolution: None,
        })
    );
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert_eq!(scene.base_dir, PathBuf::from("/scenes"));
    Ok(())
}

#[test]
fn fills_defaults() -> Result<()> {
    let scene = parse(MINIMAL)?;
    assert_eq!(
        scene.volume,
        VolumeSource::Synthetic {
            kind: Synthetic::Sphere,
            size: [64; 3]
        }
    );
    assert_eq!(scene.window, None);
    assert_eq!(scene.transfer.opacity_unit(), DEFAULT_OPACITY_UNIT);
    assert_eq!(scene.classification, Classification::Post);
    let camera = scene.camera;
    assert_eq!(camera.eye, DVec3::new(0.0, 0.0, 2.5));
    assert_eq!(camera.target, DVec3::ZERO);
    assert_eq!(camera.up, DVec3::Y);
    assert_eq!(camera.projection, Projection::Perspective { fov_y: 30.0 });
    assert_eq!((camera.width, camera.height), (256, 256));
    assert_eq!(scene.render, RenderSettings::default());
    assert_eq!(scene.render.sampling, Sampling::Step(1.0 / 256.0));
    assert_eq!(scene.shading, None);
    assert_eq!(scene.shadow, None);
    assert!(scene.warnings.is_empty());
    Ok(())
}

#[test]
fn orthographic_and_partial_tables() -> Result<()> {
    let text = format!(
        "{MINIMAL}\n[camera]\nprojection = \"orthographic\"\nwidth = 100\n\
             [render]\nslices = 300\ncompositing = \"mip\"\nframebuffer = \"rgba8\"\n\
             [shading]\nspecular = 0.5\n[shadow]\nlight_dir = [0, -1, 0]\n"
    );
    let scene = parse(&text)?;
    assert_eq!(
        scene.camera.projection,
        Projection::Orthographic { height: 1.2 }
    );
    assert_eq!((scene.camera.width, scene.camera.height), (100, 256));
    assert_eq!(scene.render.sampling, Sampling::Slices(300));
    assert_eq!(scene.render.compositing, Compositing::Mip);
    assert_eq!(scene.render.framebuffer, FramebufferFormat::Rgba8);
    assert_eq!(
        scene.shading,
        Some(Shading {
            specular: 0.5,
            light_dir: Some([0.0, -1.0, 0.0]),
            ..Shading::default()
        })
    );
    let shadow = scene.shadow.ok_or_else(|| Error::invalid("no shadow"))?;
    assert_eq!(shadow.light_color, [1.0; 3]);
    assert_eq!(shadow.ambient, 0.2);
    Ok(())
}

#[test]
fn unknown_keys_become_warnings() -> Result<()> {
    let text = format!(
        "title = \"x\"\n{MINIMAL}\nfoo = 1\n[render]\nfoo = 2\nstep = 0.01\n[lighting]\nx = 1\n"
    );
    let scene = parse(&text)?;
    let expected = [
        "unknown key `title` (ignored)",
        "unknown key `transfer.foo` (ignored)",
        "unknown key `render.foo` (ignored)",
        "unknown key `lighting` (ignored)",
    ];
    for warning in expected {
        assert!(
            scene.warnings.iter().any(|w| w == warning),
            "{warning} not in {:?}",
            scene.warnings
        );
    }
    assert_eq!(scene.warnings.len(), expected.len(), "{:?}", scene.warnings);
    assert_eq!(scene.render.sampling, Sampling::Step(0.01));
    Ok(())
}

#[test]
fn ignored_settings_warn() -> Result<()> {
    let text = format!("{MINIMAL}\n[camera]\northo_height = 2.0\n",);
    let scene = parse(&text)?;
    assert!(scene.warnings.iter().any(|w| w.contains("ortho_height")));
    let text = MINIMAL.replace(
        "synthetic = \"sphere\"",
        "synthetic = \"sphere\"\nwindow = [0, 9]",
    );
    let scene = parse(&text)?;
    assert_eq!(scene.window, None);
    assert!(scene.warnings.iter().any(|w| w.contains("volume.window")));
    Ok(())
}

#[test]
fn relative_and_absolute_paths() -> Result<()> {
    let text = MINIMAL.replace("synthetic = \"sphere\"", "path = \"data/a.raw\"");
    let scene = parse(&text)?;
    assert_eq!(
        scene.volume,
        VolumeSource::File(PathBuf::from("/scenes/data/a.raw"))
    );
    let text = MINIMAL.replace("synthetic = \"sphere\"", "path = \"/abs/b.nrrd\"");
    assert_eq!(
        parse(&text)?.volume,
        VolumeSource::File(PathBuf::from("/abs/b.nrrd"))
    );
    Ok(())
}

#[test]
fn overrides_replace_keys() -> Result<()> {
    let mut scene = parse(&format!("{MINIMAL}\n[render]\nslices = 100\n"))?;
    scene.apply(&Overrides {
        method: Some("raycast".into()),
        compositing: Some("xray".into()),
        step: Some(0.002),
        framebuffer: Some("rgba32f".into()),
        width: Some(640),
        height: Some(480),
        ..Overrides::default()
    })?;
    assert_eq!(scene.render.method, Method::Raycast);
    assert_eq!(scene.render.compositing, Compositing::XRay);
    assert_eq!(scene.render.sampling, Sampling::Step(0.002));
    assert_eq!(scene.render.framebuffer, FramebufferFormat::Rgba32F);
    assert_eq!((scene.camera.width, scene.camera.height), (640, 480));
    scene.apply(&Overrides {
        slices: Some(50),
        ..Overrides::default()
    })?;
    assert_eq!(scene.render.sampling, Sampling::Slices(50));
    // An empty override changes nothing.
    let before = scene.clone();
    scene.apply(&Overrides::default())?;
    assert_eq!(scene, before);
    Ok(())
}

#[test]
fn bad_overrides_are_errors_and_change_nothing() -> Result<()> {
    let mut scene = parse(MINIMAL)?;
    let before = scene.clone();
    let bad = [
        Overrides {
            compositing: Some("add".into()),
            ..Overrides::default()
        },
        Overrides {
            step: Some(0.01),
            slices: Some(10),
            ..Overrides::default()
        },
        Overrides {
            step: Some(-1.0),
            ..Overrides::default()
        },
        Overrides {
            framebuffer: Some("rgb10".into()),
            width: Some(64),
            ..Overrides::default()
        },
        Overrides {
            width: Some(0),
            ..Overrides::default()
        },
        Overrides {
            height: Some(100_000),
            ..Overrides::default()
        },
        Overrides {
            method: Some("  ".into()),
            ..Overrides::default()
        },
    ];
    for o in &bad {
        assert!(
            matches!(scene.apply(o), Err(Error::Invalid(_))),
            "{o:?} accepted"
        );
        assert_eq!(scene, before);
    }
    Ok(())
}

#[test]
fn malformed_scenes_are_errors() {
    let with = |table_line: &str| format!("{MINIMAL}\n{table_line}\n");
    let cases: Vec<(String, &str)> = vec![
            ("[volume\nsynthetic = 1".into(), "line 1"),
            ("this is not toml".into(), "line 1"),
            (String::new(), "missing [volume]"),
            (
                "[volume]\nsynthetic = \"sphere\"\npath = \"a.raw\"\n[transfer]\npoints = [[0,0,0,0,0]]".into(),
                "exactly one",
            ),
            ("[volume]\n[transfer]\npoints = [[0,0,0,0,0]]".into(), "volume needs"),
            (MINIMAL.replace("sphere", "torus"), "marschner-lobb"),
            ("[volume]\nsynthetic = \"sphere\"".into(), "transfer.points is required"),
            (
                MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[0.5, 1, 1, 1, 0.1], [0.2, 1, 1, 1, 0.1]"),
                "transfer.points[2]: x values must be sorted",
            ),
            (MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 1, 1, 0.1]"), "transfer.points[1] must have 5 numbers"),
            (MINIMAL.replace("0.1]", "1.5]"), "transfer.points[1]: x and a must lie in [0, 1]"),
            (MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.5, 1, 1, 1, 0.1]"), "transfer.points[1]: x and a must lie in [0, 1]"),
            (MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 1, -0.5, 1, 0.1]"), "r, g and b must not be negative"),
            (MINIMAL.replace("0.1]", "nan]"), "non-finite"),
            (MINIMAL.replace("points = [[", "points = []\n#"), "at least one"),
            (with("opacity_unit = 0"), "transfer.opacity_unit"),
            (with("classification = \"late\""), "preintegrated"),
            (with("[camera]\nwidth = 0"), "camera.width must be between 1 and 16384"),
            (with("[camera]\nheight = 20000"), "camera.height must be between 1 and 16384"),
            (with("[camera]\nwidth = \"wide\""), "line"),
            (with("[camera]\neye = [0, 0]"), "camera.eye must be three numbers"),
            (with("[camera]\neye = [0, inf, 0]"), "camera.eye"),
            (with("[camera]\neye = [0, 0, 0]"), "coincide"),
            (with("[camera]\nup = [0, 0, 1]"), "parallel"),
            (with("[camera]\nfov_y = 180"), "camera.fov_y"),
            (with("[camera]\nprojection = \"fisheye\""), "orthographic"),
            (with("[camera]\nprojection = \"orthographic\"\northo_height = -1"), "ortho_height"),
            (with("[render]\nstep = 0.01\nslices = 3"), "alternatives"),
            (with("[render]\nstep = -0.01"), "render.step"),
            (with("[render]\nstep = nan"), "render.step"),
            (with("[render]\nslices = 0"), "render.slices"),
            (with("[render]\ncompositing = \"add\""), "render.compositing"),
            (with("[render]\nframebuffer = \"rgb565\""), "rgba16f"),
            (with("[render]\nbackground = [0, 0, 0, 1]"), "render.background"),
            (with("[render]\nmethod = \"\""), "render.method"),
            (with("[shading]\nambient = -1"), "shading.ambient"),
            (with("[shadow]\nambient = 0.5"), "shadow.light_dir is required"),
            (with("[[opaque]]\ncolor = [1, 1, 1]"), "opaque[0].corners is required"),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0]]\ncolor = [1, 1, 1]"),
                "opaque[0].corners must be four",
            ),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0.5], [0, 1, 0]]\ncolor = [1, 1, 1]"),
                "opaque[0]: the corners are not planar",
            ),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]]\ncolor = [1, 1, 1]"),
                "opaque[0]: the quad is not convex",
            ),
            (
                with("[[opaque]]\ncorners = [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]"),
                "opaque[0].color is required",
            ),
            (with("[shadow]\nlight_dir = [0, 0, 0]"), "zero vector"),
            (MINIMAL.replace("\"sphere\"", "\"sphere\"\nsize = [64, 0, 64]"), "volume.size[1]"),
            (MINIMAL.replace("\"sphere\"", "\"sphere\"\nsize = [4096, 4096, 4096]"), "voxels"),
            (MINIMAL.replace("\"sphere\"", "\"sphere\"\nsize = [64, 64]"), "volume.size"),
            (
                MINIMAL.replace("synthetic = \"sphere\"", "path = \"a.raw\"\nsize = [8, 8, 8]"),
                "only applies",
            ),
            (
                MINIMAL.replace("synthetic = \"sphere\"", "path = \"a.raw\"\nwindow = [1, nan]"),
                "volume.window",
            ),
            ("volume = 3".into(), "line 1"),
        ];
    for (text, needle) in &cases {
        let message = error_message(text);
        assert!(
            message.contains(needle),
            "message `{message}` lacks `{needle}` for\n{text}"
        );
    }
}

#[test]
fn conventions_of_spec_sections_1_2_and_5() -> Result<()> {
    // An explicit window with lo = hi is a threshold, not an error.
    let file = MINIMAL.replace(
        "synthetic = \"sphere\"",
        "path = \"a.raw\"\nwindow = [7, 7]",
    );
    assert_eq!(parse(&file)?.window, Some([7.0, 7.0]));
    // Colours may exceed 1 (HDR emission).
    let hdr = parse(&MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 4, 2.5, 1, 0.1]"))?;
    assert_eq!(hdr.transfer.evaluate(1.0), [4.0, 2.5, 1.0, 0.1]);
    // shading.light_dir points from the light into the scene: the light lies at -light_dir.
    let lit = parse(&format!("{MINIMAL}[shading]\nlight_dir = [0, 0, -2]\n"))?;
    let model = ShadingModel::from(lit.shading.as_ref().expect("shading"));
    assert_eq!(model.towards_light, Some(DVec3::Z));
    // With a [shadow] table its light is the light: inherited when absent, ...
    let shadow = "[shadow]\nlight_dir = [0, -1, 0]\n";
    let inherited = parse(&format!("{MINIMAL}[shading]\nambient = 0.1\n{shadow}"))?;
    let model = ShadingModel::from(inherited.shading.as_ref().expect("shading"));
    assert_eq!(model.towards_light, Some(DVec3::Y));
    // ... the same after normalising is fine, a different one is an error.
    parse(&format!(
        "{MINIMAL}[shading]\nlight_dir = [0, -3, 0]\n{shadow}"
    ))?;
    let message = error_message(&format!(
        "{MINIMAL}[shading]\nlight_dir = [0, 1, 0]\n{shadow}"
    ));
    assert!(
        message.contains("differs from shadow.light_dir"),
        "{message}"
    );
    Ok(())
}

#[test]
fn toml_errors_carry_line_and_column() {
    let message = error_message("[volume]\nsynthetic = \"sphere\"\n[camera]\nwidth = \"wide\"\n");
    assert!(message.starts_with("line 4, column 9:"), "{message}");
}

#[test]
fn load_reports_missing_file_and_resolves_against_its_directory() -> Result<()> {
    let missing = Path::new("/nonexistent-dvr-dir/scene.toml");
    match Scene::load(missing) {
        Err(Error::File { path, message }) => {
            assert_eq!(path, missing);
            assert!(message.contains("cannot read"), "{message}");
        }
        other => panic!("expected a File error, got {other:?}"),
    }
    let dir = std::env::temp_dir().join(format!("dvr-scene-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| Error::invalid(e.to_string()))?;
    let file = dir.join("s.toml");
    let text = MINIMAL.replace("synthetic = \"sphere\"", "path = \"v.raw\"");
    std::fs::write(&file, text).map_err(|e| Error::invalid(e.to_string()))?;
    let scene = Scene::load(&file);
    let _ = std::fs::remove_dir_all(&dir);
    let scene = scene?;
    assert_eq!(scene.volume, VolumeSource::File(dir.join("v.raw")));
    assert_eq!(scene.base_dir, dir);
    Ok(())
}

#[test]
fn demo_scene_is_valid() -> Result<()> {
    let scene = Scene::demo()?;
    assert!(scene.warnings.is_empty(), "{:?}", scene.warnings);
    assert_eq!(
        scene.volume,
        VolumeSource::Synthetic {
            kind: Synthetic::MarschnerLobb,
            size: [64; 3]
        }
    );
    assert_eq!((scene.camera.width, scene.camera.height), (512, 512));
    assert_eq!(scene.render.method, Method::Slice3d);
    assert_eq!(scene.render.compositing, Compositing::Under);
    assert_eq!(scene.render.sampling, Sampling::Step(1.0 / 256.0));
    assert!(!scene.camera.is_orthographic());
    Ok(())
}

#[test]
fn enum_names_round_trip() {
    for c in Classification::ALL {
        assert_eq!(c.name().parse::<Classification>().ok(), Some(c));
    }
    for f in FramebufferFormat::ALL {
        assert_eq!(f.name().parse::<FramebufferFormat>().ok(), Some(f));
    }
}

/// Without `render.early_termination`, a ray may stop where what it drops stays within half
/// an 8-bit step of the brightest thing behind it; given, the key wins.
#[test]
fn the_default_termination_drops_at_most_half_an_eight_bit_step() -> Result<()> {
    let plain = parse(MINIMAL)?;
    assert_eq!(plain.render.early_termination, 1.0 - 1.0 / 510.0);
    let bright = parse(&MINIMAL.replace("[1.0, 1, 1, 1, 0.1]", "[1.0, 4, 1, 1, 0.1]"))?;
    assert_eq!(bright.render.early_termination, 1.0 - 1.0 / 2040.0);
    let behind = parse(&format!(
        "{MINIMAL}[render]\nbackground = [0.5, 2.0, 0.5]\n"
    ))?;
    assert_eq!(behind.render.early_termination, 1.0 - 1.0 / 1020.0);
    let given = parse(&format!("{MINIMAL}[render]\nearly_termination = 0.9\n"))?;
    assert_eq!(given.render.early_termination, 0.9);
    Ok(())
}

/// `Scene::to_toml` (what `dvr view` saves) parses back to the same scene, the volume's path
/// made absolute, for scenes that use every table.
#[test]
fn a_written_scene_parses_back_to_itself() -> Result<()> {
    let shaded_ortho = r#"
[volume]
synthetic = "marschner-lobb"
size = [17, 9, 33]
[transfer]
points = [[0.0, 0,0,0, 0.0], [0.3, 2.5,0.8,0.1, 0.2], [1.0, 1,1,1, 0.7]]
classification = "pre"
classified_format = "rgba8"
[camera]
eye = [0.1, 0.7, 2.0]
up = [0.0, 0.0, 1.0]
projection = "orthographic"
ortho_height = 1.7
width = 31
height = 17
[render]
method = "raycast"
compositing = "over"
slices = 77
early_termination = 0.9
empty_space_skipping = false
jitter = true
jitter_seed = 9
tolerance = 0.01
[shading]
gradients = "precomputed"
light_dir = [0.3, -1.0, 0.1]
[[opaque]]
corners = [[-1, -1, 0.2], [1, -1, 0.2], [1, 1, 0.2], [-1, 1, 0.2]]
color = [0.25, 0.5, 1.0]
"#;
    for text in [CONTRACT_EXAMPLE, shaded_ortho] {
        let scene = parse(text)?;
        let written = scene.to_toml();
        let again = Scene::parse(&written, Path::new("/elsewhere"), Path::new("written.toml"))?;
        let absolute = |s: &Scene| match &s.volume {
            VolumeSource::File(p) => VolumeSource::File(std::path::absolute(p).unwrap()),
            other => other.clone(),
        };
        let comparable = |s: &Scene| Scene {
            volume: absolute(s),
            warnings: Vec::new(),
            base_dir: PathBuf::new(),
            ..s.clone()
        };
        assert_eq!(comparable(&again), comparable(&scene), "{written}");
    }
    Ok(())
}

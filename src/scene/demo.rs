//! The built-in demo scene, as a scene file would write it.

/// The built-in demo scene ([`super::Scene::demo`]), as a scene file would write it.
pub const DEMO_SCENE: &str = r#"# dvr's built-in demo: the Marschner-Lobb test signal (its 64^3 sampling aliases, which
# is what it is for), with soft layers around s = 0.5 (amber) and s = 0.75 (pale blue).
[volume]
synthetic = "marschner-lobb"
size = [64, 64, 64]

[transfer]
points = [
  [0.00, 0.00, 0.00, 0.00, 0.000],
  [0.40, 0.10, 0.20, 0.50, 0.000],
  [0.47, 0.30, 0.30, 0.60, 0.004],
  [0.50, 1.00, 0.55, 0.10, 0.080],
  [0.53, 1.00, 0.80, 0.40, 0.004],
  [0.68, 0.20, 0.40, 0.90, 0.000],
  [0.75, 0.55, 0.80, 1.00, 0.060],
  [0.82, 0.30, 0.50, 1.00, 0.000],
  [1.00, 0.30, 0.50, 1.00, 0.000],
]
opacity_unit = 0.00390625
classification = "post"

[camera]
eye = [1.6, 1.1, 1.9]
target = [0.0, 0.0, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 30.0
width = 512
height = 512

[render]
method = "slice3d"
compositing = "under"
step = 0.00390625
background = [0.0, 0.0, 0.0]
framebuffer = "rgba16f"
"#;

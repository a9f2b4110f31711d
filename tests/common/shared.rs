//! What the test files share with the `dvr` binary's unit tests, which include this file too
//! (`src/bin/dvr/bench/tests.rs`): a validated context, and scene texts. Nothing here needs
//! what only integration tests have (`CARGO_BIN_EXE_dvr`, `CARGO_TARGET_TMPDIR`).

use dvr::vulkan::{Context, ContextDesc};

/// A context with the validation layer required (and synchronization validation).
pub fn context() -> Context {
    Context::new(&ContextDesc::for_tests())
        .unwrap_or_else(|e| panic!("cannot create a validated Vulkan context: {e}"))
}

/// Runs `body` with a validated context and fails if the layer reported any error.
pub fn with_context(body: impl FnOnce(&Context)) {
    let ctx = context();
    assert!(ctx.validation_enabled(), "tests need the validation layer");
    body(&ctx);
    ctx.wait_idle().expect("device idle");
    assert_eq!(
        ctx.validation_errors(),
        0,
        "the validation layer reported errors (see stderr)"
    );
}

/// The text of `sphere_scene` (tests/common/mod.rs), for a scene file: a sphere of `side`³ seen
/// from the usual oblique eye at `width x height`, its `[render]` table holding `render` and
/// followed by the whole tables of `tables`.
pub fn sphere_scene_text(
    side: u32,
    [width, height]: [u32; 2],
    render: &str,
    tables: &str,
) -> String {
    format!(
        r#"
[volume]
synthetic = "sphere"
size = [{side}, {side}, {side}]
[transfer]
points = [[0.0, 0,0,0, 0.0], [0.5, 1.0,0.5,0.2, 0.05], [1.0, 1,1,1, 0.3]]
[camera]
eye = [1.2, 0.8, 1.9]
width = {width}
height = {height}
[render]
{render}
{tables}
"#
    )
}

/// The scene `dvr bench` and `dvr sweep` are tested on (tests/bench.rs and the binary's
/// `src/bin/dvr/bench/tests.rs`): a 24³ sphere at 40x32, sliced, in `rgba32f`.
pub fn bench_scene_text() -> String {
    sphere_scene_text(
        24,
        [40, 32],
        "method = \"slice3d\"\ncompositing = \"under\"\nstep = 0.015625\n\
         background = [0.1, 0.1, 0.2]\nframebuffer = \"rgba32f\"",
        "",
    )
}

/// The 32³ sphere the opaque-geometry and reference-check tests look at (tests/opaque.rs,
/// tests/host_view.rs, tests/reference_check.rs): a blue-to-orange ramp, sampled at 1/256 of
/// the box into `rgba32f` over a dark blue background, seen by the `[camera]` keys `camera`.
/// Its `[render]` table is last: keys appended go into it.
pub fn sphere32_scene_text(camera: &str) -> String {
    format!(
        r#"
[volume]
synthetic = "sphere"
size = [32, 32, 32]

[transfer]
points = [[0.0, 0.2, 0.4, 1.0, 0.0], [0.3, 0.2, 0.6, 1.0, 0.02], [1.0, 1.0, 0.8, 0.3, 0.08]]

[camera]
{camera}

[render]
step = 0.00390625
background = [0.1, 0.1, 0.15]
framebuffer = "rgba32f"
"#
    )
}

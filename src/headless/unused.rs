//! The settings a scene gives that the method rendering it will not honour, each named in a
//! line so none is dropped without a word (`dvr render`, `bench`, `sweep` and the viewer print
//! them as warnings). What a method honours is its row in the method table.

use super::scene_renderer::rendering_method;
use crate::model::{Classification, ClassifiedFormat};
use crate::scene::{brightest, FramebufferFormat, Scene};

/// A half float's largest finite value: brighter light saturates there.
const HALF_MAX: f64 = 65504.0;

/// One line per setting `scene`'s method will not honour: pre-integration where the method
/// that renders does not pre-integrate (half-angle slicing, for a lit scene) or with an
/// extremum (which has no segments), a classified format without pre-interpolative
/// classification, early termination, skipping, the stacks' correction and jitter on methods
/// that have none (given in the file or on the command line; jitter, when on), and light a
/// half-float format cannot hold.
pub fn unused_settings(scene: &Scene) -> Vec<String> {
    let render = &scene.render;
    let method = rendering_method(scene);
    let row = method.row();
    let supports = &row.supports;
    let mut unused = Vec::new();
    if scene.classification == Classification::PreIntegrated {
        let compositing = render.compositing;
        if compositing.is_extremum() {
            unused.push(format!(
                "transfer.classification = \"preintegrated\": {} has no segments to integrate and classifies the extremum as post",
                compositing.name()
            ));
        } else if !row.classifies(Classification::PreIntegrated) {
            unused.push(format!(
                "transfer.classification = \"preintegrated\" is not built for {} yet: {method} renders post-interpolative classification, the integral pre-integration approximates",
                row.title
            ));
        }
    }
    if scene.classified_format != ClassifiedFormat::default()
        && scene.classification != Classification::Pre
    {
        unused.push(format!(
            "transfer.classified_format = \"{}\" is used only with classification = \"pre\"",
            scene.classified_format.name()
        ));
    }
    let given = |key: &str| render.given.contains(&key);
    let title = row.title;
    if given("early_termination") && !supports.early_termination {
        unused.push(format!(
            "render.early_termination is the ray casters' setting: {method} ({title}) composites every sample"
        ));
    }
    if given("empty_space_skipping") && !supports.empty_space_skipping {
        unused.push(format!(
            "render.empty_space_skipping is the single-pass ray caster's setting: {method} ({title}) does not skip"
        ));
    }
    if given("slice2d_correction") && !supports.stack_correction {
        unused.push(format!(
            "render.slice2d_correction is object-aligned slicing's setting: {method} ({title}) samples at one spacing along every ray"
        ));
    }
    if render.jitter && !supports.jitter {
        unused.push(format!(
            "render.jitter is the single-pass ray caster's setting: {method} does not jitter"
        ));
    }
    let light = brightest(&scene.transfer, render.background, &scene.opaque);
    if light > HALF_MAX && row.runs_on_gpu() {
        if render.framebuffer == FramebufferFormat::Rgba16F {
            unused.push(format!(
                "render.framebuffer = \"rgba16f\" holds at most 65504: colours up to {} saturate there (use rgba32f)",
                crate::error::Short(light)
            ));
        }
        if scene.classification == Classification::Pre
            && scene.classified_format == ClassifiedFormat::Rgba16f
        {
            unused.push(format!(
                "transfer.classified_format = \"rgba16f\" holds at most 65504: colours up to {} saturate there",
                crate::error::Short(light)
            ));
        }
    }
    unused
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::*;
    use crate::error::Result;
    use crate::scene::{override_key, Overrides};

    const MINIMAL: &str = "[volume]\nsynthetic = \"sphere\"\n[transfer]\npoints = [[0.0, 1, 1, 1, 0.0], [1.0, 1, 1, 1, 0.1]]\n";

    fn parse(text: &str) -> Result<Scene> {
        Scene::parse(text, Path::new("/scenes"), Path::new("/scenes/test.toml"))
    }

    /// `render.slice2d_correction` is slice2d's: named on any other method, from the file or
    /// the command line, even at its default.
    #[test]
    fn slice2d_correction_is_named_on_other_methods() -> Result<()> {
        let text = format!("{MINIMAL}[render]\nmethod = \"slice3d\"\nslice2d_correction = true\n");
        let scene = parse(&text)?;
        let warned = unused_settings(&scene);
        assert!(
            warned.len() == 1
                && warned[0].contains("slice2d_correction")
                && warned[0].contains("slice3d"),
            "{warned:?}"
        );
        let mut own = parse(&text.replace("\"slice3d\"", "\"slice2d\""))?;
        assert!(unused_settings(&own).is_empty());
        let mut overrides = Overrides::default();
        (override_key("slice2d-correction").expect("a key").set)(&mut overrides, "false")?;
        own.apply(&overrides)?;
        assert!(!own.render.slice2d_correction);
        let mut other = parse(MINIMAL)?;
        other.apply(&overrides)?;
        assert_eq!(
            unused_settings(&other).len(),
            1,
            "{:?}",
            unused_settings(&other)
        );
        Ok(())
    }
}

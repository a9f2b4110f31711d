//! Ray casting: each pixel's ray built exactly as docs/MODEL.md §4 does, marched front to back
//! through the box with segments that tile its span, each sampled at its midpoint with the
//! opacity of its own length.
//!
//! - [`Raycaster`]: single pass, one full-screen triangle, the march in registers;
//! - [`MultipassRaycaster`]: the course's multi-pass caster, the march in textures.
//!
//! Both read the uniform block of `shaders/raycast/cast.glsl`, written here.

mod multipass;
mod single_pass;

pub use multipass::{MultipassRaycaster, DEFAULT_STEPS_PER_PASS};
pub use single_pass::Raycaster;

use super::geometry::RenderGeometry;
use super::renderer::{FrameSettings, TargetDesc};
use super::skipping::DEFAULT_BRICK_SIZE;
use super::Classify;
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, ShadingModel};
use crate::target::TargetFormat;
use crate::vulkan::interface::gpu_block;

/// What a ray caster is built for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CastOptions {
    pub compositing: Compositing,
    /// The format the multi-pass caster accumulates in (the scene's `render.framebuffer`);
    /// the single-pass caster accumulates in registers and blends straight onto the target.
    pub framebuffer: TargetFormat,
    /// Shading and where its gradients come from; `None`: unshaded.
    pub shading: Option<(ShadingModel, Gradients)>,
    /// Skip empty bricks (emission-absorption and x-ray only: an extremum can lie in a
    /// transparent brick, so MIP/MinIP never skip).
    pub empty_space_skipping: bool,
    /// How samples are classified (docs/MODEL.md §3); pre and pre-integration refuse MIP and
    /// MinIP.
    pub classify: Classify,
}

gpu_block! {
    /// The uniform block `Cast` of `shaders/raycast/cast.glsl` (std140); its comments there
    /// say what each member holds.
    pub(crate) struct CastUniforms {
        pub(crate) eye: [f32; 4],
        pub(crate) right: [f32; 4],
        pub(crate) up: [f32; 4],
        pub(crate) forward: [f32; 4],
        pub(crate) half_extent: [f32; 4],
        pub(crate) near_box: [f32; 4],
        pub(crate) params: [f32; 4],
        pub(crate) shading: [f32; 4],
        pub(crate) light: [f32; 4],
        pub(crate) voxel: [f32; 4],
        pub(crate) spacing: [f32; 4],
        pub(crate) counts: [u32; 4],
        pub(crate) bricks: [u32; 4],
        pub(crate) clip_from_world: [f32; 16],
        pub(crate) box_from_clip: [f32; 16],
        pub(crate) depth: [f32; 4],
    }
}

/// What the caster derives besides sampling: gradients for shading, the classified volume.
pub(crate) fn derived(options: &CastOptions) -> crate::render::bindings::Derived {
    crate::render::bindings::Derived {
        gradients: options.shading.map(|(_, g)| g),
        classify: options.classify,
    }
}

/// The uniform block of `shaders/raycast/cast.glsl` for one frame of a ray caster built with
/// `options` for `geometry` and `target`; `bricks` is the brick grid and brick size when
/// skipping.
pub(crate) fn cast_uniforms(
    (geometry, target): (&RenderGeometry, &TargetDesc),
    options: &CastOptions,
    settings: &FrameSettings,
    bricks: Option<([u32; 3], u32)>,
) -> Result<CastUniforms> {
    let rays = settings.rays(target.extent)?;
    let clip_from_box = settings.view.clip_from_box();
    let step = settings.ray_step(geometry.half_extent)?;
    let threshold = settings.early_termination;
    if !(threshold > 0.0 && threshold <= 1.0) {
        return Err(Error::invalid(format!(
            "early termination {threshold} must lie in (0, 1]"
        )));
    }
    let perspective = if rays.perspective { 1.0 } else { 0.0 };
    let v3 = |v: glam::DVec3, w: f64| [v.x as f32, v.y as f32, v.z as f32, w as f32];
    let (coefficients, light) = match &options.shading {
        Some((m, _)) => (
            [m.ambient, m.diffuse, m.specular, m.shininess].map(|v| v as f32),
            m.towards_light.map_or([0.0; 4], |l| v3(l, 1.0)),
        ),
        None => ([1.0, 0.0, 0.0, 1.0], [0.0; 4]),
    };
    let (grid, brick_size) = bricks.unwrap_or(([1; 3], DEFAULT_BRICK_SIZE));
    let twice_spacing = geometry.spacing.map(|s| (2.0 * s) as f32);
    let jitter = if settings.jitter_seed.is_some() {
        1.0
    } else {
        0.0
    };
    // Where the central ray crosses the plane through the box's centre, in f64: the single-pass
    // caster starts its rays there rather than at a far eye (shaders/raycast/cast.glsl).
    let along = -rays.eye.dot(rays.forward) / rays.forward.length_squared();
    let near_box = rays.eye + along * rays.forward;
    Ok(CastUniforms {
        eye: v3(rays.eye, perspective),
        right: v3(rays.right, 1.0),
        up: v3(rays.up, 1.0),
        forward: v3(rays.forward, step),
        half_extent: v3(geometry.half_extent, threshold),
        near_box: v3(near_box, jitter),
        params: [
            geometry.scalar_mapping[0],
            geometry.scalar_mapping[1],
            (1.0 / geometry.opacity_unit()) as f32,
            geometry.table_size as f32,
        ],
        shading: coefficients,
        light,
        voxel: [
            1.0 / geometry.dims[0] as f32,
            1.0 / geometry.dims[1] as f32,
            1.0 / geometry.dims[2] as f32,
            brick_size as f32,
        ],
        spacing: [
            twice_spacing[0],
            twice_spacing[1],
            twice_spacing[2],
            options.classify.preintegration().unwrap_or(0.0) as f32,
        ],
        counts: [
            0,
            settings.jitter_seed.unwrap_or(0),
            target.extent.width,
            target.extent.height,
        ],
        bricks: [grid[0], grid[1], grid[2], 0],
        clip_from_world: clip_from_box.as_mat4().to_cols_array(),
        box_from_clip: clip_from_box.inverse().as_mat4().to_cols_array(),
        depth: target.depth_uniform(),
    })
}

/// Both casters' shaders' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    let mut interfaces = single_pass::interface();
    interfaces.extend(multipass::interface());
    interfaces
}

//! Slicing: planes through the box, their polygons computed in the vertex shader
//! (`shaders/slicing/slice.vert`), composited by fixed-function blending.
//!
//! - [`Slice3d`]: view-aligned 3D-texture slicing;
//! - [`Slice2d`]: object-aligned slicing through three stacks of 2D slices;
//! - [`HalfAngle`]: half-angle slicing with volumetric shadows.
//!
//! What both share lives here: where a frame's planes lie ([`SlicePlan`]) and the uniform
//! block of `shaders/common/frame.glsl` (`FrameUniforms`).

mod halfangle;
mod passes;
mod slice2d;
mod slice3d;

pub use halfangle::{half_angle, light_camera, EyeOrder, HalfAngle, HalfAnglePlan};
pub use slice2d::{stack_axis, Slice2d, StackPlan, SLICE2D_REFUSES_BRICKS};
pub use slice3d::Slice3d;

use ash::vk;
use glam::{DMat4, DVec3, DVec4};

use super::geometry::RenderGeometry;
use super::Classify;
use crate::camera::box_corners;
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, Sampling, ShadingModel};
use crate::target::TargetFormat;
use crate::view::{DepthDirection, View, ViewRays};
use crate::vulkan::interface::gpu_block;

/// The most slices one draw makes; more is a mistake in the scene rather than a request.
pub const MAX_SLICES: u32 = 1 << 20;

/// Where the slices of one frame lie: depth of the first plane from the eye along the view
/// direction, spacing, and count.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlicePlan {
    pub first_depth: f64,
    pub spacing: f64,
    pub count: u32,
}

impl SlicePlan {
    /// Planes perpendicular to the view's central ray, centred in slabs that tile the box's
    /// depth range in front of the eye.
    pub fn new(rays: &ViewRays, half: DVec3, sampling: Sampling) -> Result<Self> {
        Self::along(rays.axis(), rays.eye, half, sampling, true)
    }

    /// Planes perpendicular to unit `axis`, at depths along it measured from `eye`, tiling the
    /// box's range (only the part in front of the eye when `in_front_only`).
    pub fn along(
        axis: DVec3,
        eye: DVec3,
        half: DVec3,
        sampling: Sampling,
        in_front_only: bool,
    ) -> Result<Self> {
        let depths = box_corners(half).map(|c| (c - eye).dot(axis));
        let nearest = depths.iter().copied().fold(f64::INFINITY, f64::min);
        let nearest = if in_front_only {
            nearest.max(0.0)
        } else {
            nearest
        };
        let farthest = depths.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let range = farthest - nearest;
        if range <= 0.0 {
            return Ok(Self {
                first_depth: nearest,
                spacing: 1.0,
                count: 0,
            });
        }
        let (step, count) = match sampling {
            Sampling::Step(step) if step.is_finite() && step > 0.0 => {
                let count = (range / step).ceil();
                (step, count)
            }
            Sampling::Slices(count) if count > 0 => (range / f64::from(count), f64::from(count)),
            _ => {
                return Err(Error::invalid(format!(
                    "slice spacing {sampling:?} must be a positive step or count"
                )))
            }
        };
        if count > f64::from(MAX_SLICES) {
            return Err(Error::invalid(format!(
                "{count} slices exceed the limit of {MAX_SLICES}; use a larger step"
            )));
        }
        Ok(Self {
            first_depth: nearest + 0.5 * step,
            spacing: step,
            count: count as u32,
        })
    }
}

/// The smallest cosine to their planes' axis that the slicers sample a view's rays at: the
/// planes are `1 / cos` times farther apart along a ray than along the axis, and that grows
/// without bound where rays run nearly parallel to the planes (slice3d from inside at 175°:
/// RMSE 0.09 against the reference where raycast has 7e-5; at 178°, 0.42). 1/20: rays up to
/// 87.1° from the axis, a 170° view along it (its corners at 86.5°).
pub(crate) const MIN_COSINE: f64 = 0.05;

/// The smallest cosine between unit `axis` and a ray of `rays` that can meet the box of
/// half-extent `half`, negative where such a ray runs against `axis`. A perspective view's
/// rays span the cone of its corner rays, and the rays that meet the box from outside lie in
/// the cone of the directions to its corners; over either cone the smallest cosine is at a
/// corner where all are positive (the cosine's superlevel sets are convex cones). From
/// inside, or with a corner behind the eye along `axis`, every ray of the view may meet it.
pub(crate) fn smallest_cosine_meeting_the_box(rays: &ViewRays, half: DVec3, axis: DVec3) -> f64 {
    if !rays.perspective {
        return rays.axis().dot(axis);
    }
    let view = [(-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0), (1.0, 1.0)]
        .map(|(x, y)| (rays.forward + x * rays.right + y * rays.up).normalize())
        .iter()
        .map(|d| d.dot(axis))
        .fold(1.0f64, f64::min);
    let towards_corners = box_corners(half)
        .iter()
        .map(|c| (*c - rays.eye).normalize_or_zero().dot(axis))
        .fold(f64::INFINITY, f64::min);
    let inside = (rays.eye.abs() - half).max_element() < 0.0;
    if inside || towards_corners <= 0.0 {
        view
    } else {
        view.max(towards_corners)
    }
}

/// Refuses a view whose rays that can meet the box lie less than [`MIN_COSINE`] along the
/// planes' axis (`cosine`, [`smallest_cosine_meeting_the_box`]): in one line naming `method`,
/// the axis (`from`) and what to change (`instead`).
pub(crate) fn refuse_oblique_rays(
    method: &str,
    cosine: f64,
    from: &str,
    instead: &str,
) -> Result<()> {
    if cosine >= MIN_COSINE {
        return Ok(());
    }
    let degrees = cosine.clamp(-1.0, 1.0).acos().to_degrees();
    let what = if cosine > 0.0 {
        format!(
            "meet the slices {:.0} times farther apart than render.step (at most {:.0})",
            1.0 / cosine,
            1.0 / MIN_COSINE
        )
    } else {
        "run parallel to the slices or cross them against their order".to_owned()
    };
    Err(Error::invalid(format!(
        "render.method = \"{method}\" cannot draw this view: its rays up to {degrees:.1} degrees from {from} {what}; {instead}"
    )))
}

/// A twentieth of the largest pixel footprint on the box: far more than rasterisation's
/// sub-pixel snapping, far less than a pixel.
fn proxy_margin(rays: &ViewRays, half: DVec3) -> f64 {
    let axis = rays.axis();
    let far = box_corners(half)
        .iter()
        .map(|c| (*c - rays.eye).dot(axis))
        .fold(0.0f64, f64::max);
    0.05 * rays.pixel_footprint(far)
}

/// One view as the slicing shaders see it: its box-space rays, its clip-from-box matrix, and
/// its near plane in box space.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SliceView {
    pub(crate) rays: ViewRays,
    pub(crate) clip_from_box: DMat4,
    /// The near plane as `(n, d)`, `n` of unit length: `dot(n, p) + d` is the box-space
    /// distance of `p` from the plane, positive on the side the view rasterises.
    pub(crate) near_plane: DVec4,
}

impl SliceView {
    pub(crate) fn new(view: &View, extent: vk::Extent2D) -> Result<Self> {
        let clip_from_box = view.clip_from_box();
        // Clip depth z / w lies beyond the near plane where z >= 0 (standard) or z <= w
        // (reversed): a half-space of homogeneous box points, whatever the projection.
        let plane = match view.depth {
            DepthDirection::Standard => clip_from_box.row(2),
            DepthDirection::Reversed => clip_from_box.row(3) - clip_from_box.row(2),
        };
        let length = plane.truncate().length();
        if !(length.is_finite() && length > 0.0) {
            return Err(Error::invalid(
                "the view's projection has no near plane in box space",
            ));
        }
        Ok(Self {
            rays: view.rays(extent.width, extent.height)?,
            clip_from_box,
            near_plane: plane / length,
        })
    }
}

/// What a plain slicer ([`Slice3d`], [`Slice2d`]) is built for.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SliceOptions {
    pub compositing: Compositing,
    /// The format an accumulation image blends in (the scene's `render.framebuffer`), where
    /// the slicer needs one.
    pub framebuffer: TargetFormat,
    /// Shading and where its gradients come from; `None`: unshaded. Shading applies to
    /// emission-absorption only (MIP/MinIP and x-ray have no colour to shade).
    pub shading: Option<(ShadingModel, Gradients)>,
    /// How samples are classified (docs/MODEL.md §3).
    pub classify: Classify,
}

/// The slicers' shaders' interfaces (every slicer's own bindings together), for the
/// reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::render::bindings::SharedBindings;
    use crate::vulkan::descriptor::BindingKind;
    let own = [
        (passes::EXTREMUM_BINDING, BindingKind::Sampled),
        (halfangle::LIGHT_BINDING, BindingKind::Sampled),
        (slice2d::STACK_BINDING, BindingKind::Sampled),
    ];
    [
        "common/fullscreen.vert",
        "slicing/slice.vert#",
        "slicing/slice.frag#",
        "slicing/resolve_extremum.frag",
    ]
    .map(|shader| SharedBindings::interface::<FrameUniforms>(shader, &own))
    .to_vec()
}

gpu_block! {
    /// The uniform block `Frame` of `shaders/common/frame.glsl` (std140, 496 bytes); its
    /// comments there say what each member holds.
    pub(crate) struct FrameUniforms {
        pub(crate) clip_from_world: [f32; 16],
        pub(crate) eye: [f32; 4],
        pub(crate) forward: [f32; 4],
        pub(crate) half_extent: [f32; 4],
        pub(crate) background: [f32; 4],
        pub(crate) params: [f32; 4],
        pub(crate) counts: [u32; 4],
        pub(crate) shading: [f32; 4],
        pub(crate) light: [f32; 4],
        pub(crate) voxel: [f32; 4],
        pub(crate) spacing: [f32; 4],
        pub(crate) light_clip_from_world: [f32; 16],
        pub(crate) light_dir: [f32; 4],
        pub(crate) light_color: [f32; 4],
        pub(crate) view_forward: [f32; 4],
        pub(crate) box_from_clip: [f32; 16],
        pub(crate) depth: [f32; 4],
        pub(crate) start_plane: [f32; 4],
        pub(crate) stack_u: [f32; 4],
        pub(crate) stack_v: [f32; 4],
        pub(crate) stack_layers: [f32; 4],
        pub(crate) near_plane: [f32; 4],
    }
}

impl FrameUniforms {
    /// Everything but the counts and the light of shadows: slices along `axis` as `plan`
    /// says, seen by `view`, `depth` saying whether the host's depth is bound (`x`) and one
    /// over the target's size (`yz`).
    pub(crate) fn new(
        geometry: &RenderGeometry,
        view: &SliceView,
        (axis, plan): (DVec3, SlicePlan),
        shading: Option<&ShadingModel>,
        depth: [f32; 4],
    ) -> Self {
        let v4 = |v: DVec3, w: f64| [v.x as f32, v.y as f32, v.z as f32, w as f32];
        let rays = &view.rays;
        let perspective = if rays.perspective { 1.0 } else { 0.0 };
        let twice = geometry.spacing.map(|s| 2.0 * s);
        Self {
            clip_from_world: view.clip_from_box.as_mat4().to_cols_array(),
            box_from_clip: view.clip_from_box.inverse().as_mat4().to_cols_array(),
            depth,
            eye: v4(rays.eye, perspective),
            forward: v4(axis, plan.spacing),
            // Slice 0's plane as `dot(axis, p) = c`, in f64: from a far eye its depth is large,
            // the plane itself near the box (shaders/slicing/slice.vert).
            half_extent: v4(geometry.half_extent, axis.dot(rays.eye) + plan.first_depth),
            background: v4(DVec3::ZERO, proxy_margin(rays, geometry.half_extent)),
            params: [
                geometry.scalar_mapping[0],
                geometry.scalar_mapping[1],
                (1.0 / geometry.opacity_unit()) as f32,
                geometry.table_size as f32,
            ],
            counts: [plan.count, 0, 1, 0],
            shading: shading.map_or([1.0, 0.0, 0.0, 1.0], |m| {
                [m.ambient, m.diffuse, m.specular, m.shininess].map(|v| v as f32)
            }),
            light: shading
                .and_then(|m| m.towards_light)
                .map_or([0.0; 4], |l| v4(l, 1.0)),
            voxel: [
                1.0 / geometry.dims[0] as f32,
                1.0 / geometry.dims[1] as f32,
                1.0 / geometry.dims[2] as f32,
                0.0,
            ],
            spacing: v4(DVec3::from_array(twice), 0.0),
            light_clip_from_world: [0.0; 16],
            light_dir: [0.0; 4],
            light_color: [0.0; 4],
            view_forward: v4(rays.axis(), 0.0),
            start_plane: v4(rays.start_normal, 0.0),
            stack_u: [0.0; 4],
            stack_v: [0.0; 4],
            stack_layers: [0.0; 4],
            near_plane: view.near_plane.as_vec4().to_array(),
        }
    }
}

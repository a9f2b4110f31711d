//! A scene made ready to render repeatedly: the volume and transfer table uploaded, the target
//! and the method's renderer built once, then any number of frames with any camera of the same
//! size. This is what `dvr render` and the benchmark harness drive.

use ash::vk;

use super::offscreen::{cmd_clear_target, time_frame, FrameTiming};
use super::opaque_scene::{OpaqueScene, DEPTH_FORMAT as OPAQUE_DEPTH_FORMAT};
use crate::camera::{intersect_box, Camera};
use crate::error::{Error, Result};
use crate::model::{Classification, Compositing, Lod, Method};
use crate::output::FloatImage;
use crate::render::methods::{self, MethodInputs, MethodRow, Shadows};
use crate::render::renderer::{camera_reach, FrameSettings, Renderer};
use crate::render::shading_of;
use crate::render::Classify;
use crate::scene::Scene;
use crate::target::RenderTarget;
use crate::target::TargetDesc;
use crate::transfer::texture::{table_size_for, TransferTexture};
use crate::view::{DepthDirection, View};
use crate::volume::bricks::{back_to_front, downsample, Viewpoint};
use crate::volume::texture::VolumeTexture;
use crate::volume::Volume;
use crate::vulkan::{Access, Context};

/// What one frame of a [`SceneRenderer`] cost and did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameReport {
    pub timing: FrameTiming,
    /// Slices drawn (slicing methods).
    pub slices: Option<u32>,
    /// Volume samples taken: slice fragments for slicing (the fragment count), or the sum over
    /// pixels of the segments along each ray for ray casting (before termination or skipping).
    pub samples: Option<u64>,
    /// For a volume larger than its brick pool, the passes over groups of bricks it took.
    pub bricks: Option<BrickPasses>,
}

/// How a frame of a volume larger than its brick pool was drawn: passes over groups of
/// bricks, back to front, each blended over the ones before (docs/MODEL.md, "Bricks and
/// levels").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct BrickPasses {
    pub passes: u32,
    /// Bricks loaded into the pool over the frame (the visible ones, each once).
    pub loaded: u64,
    /// The volume's bricks and the pool's slots.
    pub bricks: u64,
    pub slots: u64,
}

/// A GPU method ready to render frames of one scene.
pub struct SceneRenderer {
    ctx: Context,
    scene: Scene,
    half_extent: glam::DVec3,
    // Declared before the textures it samples, so it is dropped first.
    renderer: Box<dyn Renderer>,
    /// The scene's `[[opaque]]` quads, drawn as a host would before the volume.
    opaque: Option<OpaqueScene>,
    warnings: Vec<String>,
    target: RenderTarget,
    _table: TransferTexture,
    texture: VolumeTexture,
    /// For a pool smaller than the volume: the volume its groups of bricks are loaded from,
    /// and the bricks the transfer function can see (the rest stay out of every pass).
    groups_from: Option<(Volume, Vec<u64>)>,
}

impl SceneRenderer {
    /// Uploads `volume` (the scene's volume) and builds the scene's method.
    pub fn new(ctx: &Context, scene: &Scene, volume: &Volume) -> Result<Self> {
        if !methods::row(scene.render.method).runs_on_gpu() {
            return Err(Error::invalid(
                "the reference renders on the CPU (headless::render_scene)",
            ));
        }
        let level = level_of_detail(scene, volume)?;
        let volume = level.as_ref().unwrap_or(volume);
        let options = super::upload_options(scene, ctx, volume)?;
        let texture = VolumeTexture::upload(ctx, volume, options)?;
        let table = TransferTexture::new(ctx, &scene.transfer, table_size_for(ctx))?;
        let camera = scene.camera;
        let format = scene.render.framebuffer;
        let target = RenderTarget::new(ctx, camera.width, camera.height, format)?;
        let opaque = (!scene.opaque.is_empty())
            .then(|| {
                OpaqueScene::new(
                    ctx,
                    &scene.opaque,
                    format.vk(),
                    target.extent(),
                    DepthDirection::Reversed,
                )
            })
            .transpose()?;
        let desc = TargetDesc {
            depth_format: opaque.as_ref().map(|_| OPAQUE_DEPTH_FORMAT),
            ..target.desc()
        };
        let (renderer, warning) = build_renderer(ctx, scene, (&texture, &table), &desc)?;
        let groups_from = match texture.bricks() {
            Some(pool) if !pool.holds_every_brick() => {
                refuse_passes(scene, renderer.method(), pool)?;
                Some((volume.clone(), visible_bricks(scene, pool, table.size())))
            }
            _ => None,
        };
        Ok(Self {
            ctx: ctx.clone(),
            scene: scene.clone(),
            half_extent: volume.half_extent(),
            renderer,
            opaque,
            warnings: warning.into_iter().collect(),
            target,
            _table: table,
            texture,
            groups_from,
        })
    }

    /// Renders one frame with `camera` (of the scene's image size) and measures it; the image
    /// stays on the GPU until [`Self::read_image`].
    pub fn render(&mut self, camera: &Camera) -> Result<FrameReport> {
        if (camera.width, camera.height) != (self.scene.camera.width, self.scene.camera.height) {
            return Err(Error::invalid(
                "a SceneRenderer renders at the scene's image size",
            ));
        }
        let settings = frame_settings(&self.scene, camera);
        let Some((groups, passes)) = self.brick_groups(&settings)? else {
            return self.render_pass((camera, &settings), true);
        };
        let mut report = FrameReport::default();
        for (index, group) in groups.iter().enumerate() {
            let (volume, _) = self
                .groups_from
                .as_ref()
                .ok_or_else(|| Error::invalid("brick groups without the volume they come from"))?;
            let pool = self
                .texture
                .bricks_mut()
                .ok_or_else(|| Error::invalid("brick groups without a pool"))?;
            pool.load(&self.ctx, volume, group)?;
            let pass = self.render_pass((camera, &settings), index == 0)?;
            report.timing.gpu_ms += pass.timing.gpu_ms;
            report.timing.wall_ms += pass.timing.wall_ms;
            report.timing.cpu_record_us += pass.timing.cpu_record_us;
            report.timing.fragments = match (report.timing.fragments, pass.timing.fragments) {
                (Some(a), Some(b)) => Some(a + b),
                (a, b) => a.or(b),
            };
            report.slices = pass.slices;
            report.samples = pass.samples;
        }
        report.bricks = Some(passes);
        Ok(report)
    }

    /// Bricks in groups of the pool's size, back to front from the view of `settings`, for a
    /// volume larger than its pool (`None` otherwise); one group, perhaps empty, at least;
    /// and what the passes over them will report.
    fn brick_groups(
        &self,
        settings: &FrameSettings,
    ) -> Result<Option<(Vec<Vec<u64>>, BrickPasses)>> {
        let (Some((_, visible)), Some(pool)) = (&self.groups_from, self.texture.bricks()) else {
            return Ok(None);
        };
        let extent = self.target.extent();
        let rays = settings.rays(extent)?;
        let grid = pool.layout().levels()[0];
        let h = self.half_extent;
        // Box space to the level's voxel-centre coordinates, p = t n - 1/2.
        let voxel = |x: glam::DVec3| -> [f64; 3] {
            std::array::from_fn(|a| (x[a] / (2.0 * h[a]) + 0.5) * f64::from(grid.dims[a]) - 0.5)
        };
        let viewpoint = match rays.perspective {
            true => Viewpoint::Eye(voxel(rays.eye)),
            false => Viewpoint::Direction(rays.forward.to_array()),
        };
        let order = back_to_front(&grid, pool.layout().size(), viewpoint, visible);
        let per_pass = pool.capacity().max(1) as usize;
        let mut groups: Vec<Vec<u64>> = order.chunks(per_pass).map(<[u64]>::to_vec).collect();
        if groups.is_empty() {
            groups.push(Vec::new());
        }
        let passes = BrickPasses {
            passes: groups.len() as u32,
            loaded: visible.len() as u64,
            bricks: grid.count(),
            slots: pool.capacity(),
        };
        Ok(Some((groups, passes)))
    }

    /// One pass of the frame `settings` over the target, measured: the first clears it (and
    /// draws the opaque quads), the later ones blend over what is there.
    fn render_pass(
        &mut self,
        (camera, settings): (&Camera, &FrameSettings),
        first: bool,
    ) -> Result<FrameReport> {
        let render = &self.scene.render;
        let view = settings.view;
        // SAFETY: every earlier frame of this renderer was submitted and waited for
        // (`time_frame`).
        let plan = unsafe { self.renderer.prepare(0, settings)? };
        let renderer = &*self.renderer;
        let opaque = self.opaque.as_ref();
        let background = render.background;
        let device = self.ctx.device();
        let reloaded = self.groups_from.is_some();
        // SAFETY: this renderer owns the textures its method samples, the opaque scene and
        // the target it was made for.
        let timing = unsafe {
            time_frame(&self.ctx, &self.target, |cmd, target, marks| {
                let target = match (first, opaque) {
                    (true, Some(scene)) => {
                        scene.cmd_draw(cmd, target, background, view.clip_from_box())
                    }
                    (true, None) => {
                        cmd_clear_target(device, cmd, target, background);
                        *target
                    }
                    (false, Some(scene)) => scene.view_of(target),
                    (false, None) => *target,
                };
                if reloaded {
                    // The pool's bricks changed: what is derived per texel follows.
                    renderer.cmd_volume_changed(cmd);
                }
                renderer.cmd_draw(cmd, 0, &target, marks)
            })?
        };
        let samples = match plan.slices {
            Some(_) => timing.fragments,
            None => {
                let step = render.sampling.step(self.half_extent);
                Some(ray_samples(camera, self.half_extent, step))
            }
        };
        Ok(FrameReport {
            timing,
            slices: plan.slices,
            samples,
            bricks: None,
        })
    }

    /// The context it renders with.
    pub fn context(&self) -> &Context {
        &self.ctx
    }

    /// The last frame's image.
    pub fn read_image(&self) -> Result<FloatImage> {
        self.target.read_back(&self.ctx, Access::ColorAttachment)
    }

    /// What differs from what the scene asked for (see [`resolve_method`]).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The method that renders (see [`resolve_method`]).
    pub fn method(&self) -> Method {
        self.renderer.method()
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The target's extent.
    pub fn extent(&self) -> vk::Extent2D {
        self.target.extent()
    }
}

/// The level `render.lod` names, where it names one above 0 (docs/MODEL.md, "Bricks and
/// levels": each level halves every axis of the one before, each voxel the mean of those it
/// covers, in the same box): `None` for level 0 and for `"auto"`, which renders level 0 until
/// samples choose their levels. A level past the last (the first of one voxel) is refused in
/// one line.
pub fn level_of_detail(scene: &Scene, volume: &Volume) -> Result<Option<Volume>> {
    let Lod::Level(level) = scene.render.lod else {
        return Ok(None);
    };
    let largest = volume.dims().into_iter().max().unwrap_or(1);
    let last = largest.next_power_of_two().ilog2();
    if level > last {
        return Err(Error::invalid(format!(
            "render.lod {level}: this volume's levels are 0 to {last} (the last of one voxel)"
        )));
    }
    let mut coarser: Option<Volume> = None;
    for _ in 0..level {
        coarser = Some(downsample(coarser.as_ref().unwrap_or(volume))?);
    }
    Ok(coarser)
}

/// Refuses what several passes over groups of bricks cannot draw yet, in one line naming the
/// pool and the budget: an extremum (a pass's maximum classified is not the classified
/// maximum), pre-integration (a segment's ends may lie in another pass's bricks) and
/// half-angle slicing (the light crosses every pass's bricks).
fn refuse_passes(
    scene: &Scene,
    method: Method,
    pool: &crate::volume::pool::BrickPool,
) -> Result<()> {
    let why = if scene.render.compositing.is_extremum() {
        Some(format!(
            "compositing = \"{}\"",
            scene.render.compositing.name()
        ))
    } else if scene.classification == Classification::PreIntegrated {
        Some("classification = \"preintegrated\"".to_owned())
    } else if method == Method::HalfAngle {
        Some("halfangle's shadows".to_owned())
    } else {
        None
    };
    match why {
        Some(why) => Err(Error::invalid(format!(
            "{why} cannot render a volume of {} bricks in passes over a pool of {} (the memory budget's): raise DVR_MEMORY_BUDGET",
            pool.layout().levels()[0].count(),
            pool.capacity()
        ))),
        None => Ok(()),
    }
}

/// The bricks of `pool` whose range the scene's transfer function gives any opacity (with
/// the table's interpolation, one entry of a table of `table_size` either side): the others
/// hold nothing a ray can see and are never loaded.
fn visible_bricks(
    scene: &Scene,
    pool: &crate::volume::pool::BrickPool,
    table_size: u32,
) -> Vec<u64> {
    let widen = 1.0 / f64::from(table_size.max(2) - 1);
    pool.ranges()
        .iter()
        .enumerate()
        .filter(|(_, [lo, hi])| {
            let (lo, hi) = (f64::from(*lo) - widen, f64::from(*hi) + widen);
            // A brick of NaNs alone (an empty range) is kept: nothing says it is transparent.
            let ordered = lo.is_finite() && hi.is_finite() && lo <= hi;
            !ordered || scene.transfer.max_opacity(lo.max(0.0), hi.min(1.0)) > 0.0
        })
        .map(|(index, _)| index as u64)
        .collect()
}

/// The renderer of `scene`'s method (see [`resolve_method`]) for `textures` (its volume and
/// transfer table) and `target`, the scene's settings applied: what a host embedding a scene
/// file builds. Returns it with a warning when the method that renders is not the one the
/// scene names.
pub fn build_renderer(
    ctx: &Context,
    scene: &Scene,
    textures: (&VolumeTexture, &TransferTexture),
    target: &TargetDesc,
) -> Result<(Box<dyn Renderer>, Option<String>)> {
    let shadow = scene.shadow.as_ref().and_then(|s| s.light());
    let (method, warning) = resolve_method(
        scene.render.method,
        shadow.is_some(),
        scene.render.compositing,
    )?;
    let row = methods::row(method);
    let light_extent = |light| {
        let extent = scene
            .shadow
            .as_ref()
            .and_then(|s| s.light_resolution)
            .map_or(target.extent, |[width, height]| vk::Extent2D {
                width,
                height,
            });
        (light, extent)
    };
    let inputs = MethodInputs {
        textures,
        target,
        compositing: scene.render.compositing,
        framebuffer: scene.render.framebuffer,
        shading: shading_of(scene),
        classify: scene_classify(scene, textures.0, row)?,
        empty_space_skipping: scene.render.empty_space_skipping,
        stack_correction: scene.render.slice2d_correction,
        light: shadow.map(light_extent),
    };
    Ok((row.build(ctx, &inputs)?, warning))
}

/// How `scene` classifies on `row`'s method: pre with its classified format (checked),
/// pre-integration with a table for its step where the integral has segments (an extremum
/// classifies post) and the method pre-integrates, else post.
fn scene_classify(scene: &Scene, volume: &VolumeTexture, row: &MethodRow) -> Result<Classify> {
    if let Some(format) = scene.pre_classification()? {
        return Ok(Classify::Pre(format));
    }
    let segments = !scene.render.compositing.is_extremum();
    let integrates = row.classifies(Classification::PreIntegrated);
    Ok(
        if scene.classification == Classification::PreIntegrated && segments && integrates {
            Classify::PreIntegrated {
                segment: scene.render.sampling.step(volume.half_extent()),
            }
        } else {
            Classify::Post
        },
    )
}

/// The method that renders a scene, and a warning when it is not the one the scene names
/// (each method's [`Shadows`] in the method table).
///
/// - `slice3d` with a `[shadow]` table is half-angle slicing; `halfangle` without one is an
///   error.
/// - Shadows light emission-absorption only: with `mip`, `minip` or `xray` the light is left
///   out (as the reference does), with a warning.
/// - Ray casters and object-aligned slicing cast no shadows: a `[shadow]` scene renders with
///   `halfangle`, with a warning, rather than not at all.
pub fn resolve_method(
    method: Method,
    shadows: bool,
    compositing: Compositing,
) -> Result<(Method, Option<String>)> {
    let mut warning = None;
    let lit = shadows && compositing.is_emission_absorption();
    if shadows && !lit {
        warning = Some(format!(
            "shadows (docs/MODEL.md §6) light emission-absorption only; rendering {compositing} without the [shadow] light"
        ));
    }
    let resolved = match methods::row(method).shadows {
        Shadows::Casts { .. } if lit => method,
        Shadows::Casts { .. } if !shadows => {
            return Err(Error::invalid(format!(
                "method {method} needs a [shadow] table (docs/MODEL.md §6)"
            )))
        }
        Shadows::Casts { unlit } => unlit,
        Shadows::RendersWith {
            method: lit_by,
            warns,
        } if lit => {
            if warns {
                warning = Some(format!(
                    "method {method} casts no shadows; rendering the [shadow] scene with {lit_by}"
                ));
            }
            lit_by
        }
        Shadows::RendersWith { .. } => method,
        Shadows::Evaluates => {
            return Err(Error::invalid(format!(
                "method {method} has no GPU renderer"
            )))
        }
    };
    Ok((resolved, warning))
}

/// The method that renders `scene` ([`resolve_method`] with its `[shadow]` light), or the one
/// it names where that cannot render it (estimates then describe the nearest method).
pub fn rendering_method(scene: &Scene) -> Method {
    let render = &scene.render;
    let lit = scene.shadow.as_ref().and_then(|s| s.light()).is_some();
    resolve_method(render.method, lit, render.compositing).map_or(render.method, |(m, _)| m)
}

/// The frame `scene`'s settings ask for, seen through `camera` (the scene's or a host's, such
/// as the viewer's orbiting one): its view reaching the box and the opaque quads, its
/// sampling, early termination and jitter.
pub fn frame_settings(scene: &Scene, camera: &Camera) -> FrameSettings {
    let render = &scene.render;
    FrameSettings {
        view: View::of_camera(camera, scene_reach(camera, scene)),
        sampling: render.sampling,
        early_termination: render.early_termination,
        jitter_seed: render.jitter.then_some(render.jitter_seed),
    }
}

/// How far an orthographic camera's depth range must reach for `scene`: its box and its
/// opaque quads, with room to spare.
fn scene_reach(camera: &Camera, scene: &Scene) -> f64 {
    let forward = camera.frame().forward;
    scene
        .opaque
        .iter()
        .flat_map(|q| q.corners)
        .map(|c| 2.0 * (c - camera.eye).dot(forward) + 1.0)
        .fold(camera_reach(camera), f64::max)
}

/// Segments a ray caster marches for `camera`: per pixel, its path through the box over `step`.
pub fn ray_samples(camera: &Camera, half: glam::DVec3, step: f64) -> u64 {
    (0..camera.height)
        .flat_map(|py| (0..camera.width).map(move |px| (px, py)))
        .map(|(px, py)| {
            intersect_box(&camera.ray(px, py), half)
                .map_or(0, |(t0, t1)| ((t1 - t0) / step).ceil() as u64)
        })
        .sum()
}

//! The headless driver: a scene file, its volume and a device in, an image out. It stands
//! above the renderers (`render/`) and the scene file (`scene/`), which it joins: choosing a
//! scene's method and building its renderer ([`scene_renderer`]), owning the target and timing
//! a frame ([`offscreen`]), the opaque quads' depth ([`opaque_scene`]), the device budget of a
//! scene ([`footprint`]) checked before its volume is read, the settings its method will not
//! honour ([`unused_settings`]), and the accuracy model ([`accuracy`]): the speed settings a
//! scene leaves to the error it tolerates, and the budget a render is held to. Nothing below
//! imports it (docs/ARCHITECTURE.md).

pub mod accuracy;
pub mod footprint;
pub mod offscreen;
pub mod opaque_scene;
pub mod roofline;
pub mod scene_renderer;
mod unused;

pub use unused::unused_settings;

use crate::error::{Error, Result};
use crate::model::{Bricking, Classification, Method, ShadingModel};
use crate::output::FloatImage;
use crate::reference::{render_reference, ReferenceOptions};
use crate::scene::{Scene, Shadow, VolumeSource};
use crate::volume::bricks::BrickSize;
use crate::volume::texture::UploadOptions;
use crate::volume::{Probe, Volume};
use crate::vulkan::{Context, Role};
use scene_renderer::SceneRenderer;

/// An image rendered headless, with what it cost.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub image: FloatImage,
    /// GPU time of the frame (timestamp queries), in milliseconds; `None` on the CPU.
    pub gpu_ms: Option<f64>,
    /// Slices drawn, for slicing methods.
    pub slices: Option<u32>,
    /// The method that rendered (`slice3d` with a `[shadow]` table renders as `halfangle`).
    pub method: Method,
    /// What differs from what the scene asked for, one line each.
    pub warnings: Vec<String>,
    /// What the GPU method built on the device while it rendered; `None` on the CPU.
    pub resources: Option<crate::vulkan::ResourceReport>,
    /// For a volume larger than its brick pool, the passes over groups of bricks it took.
    pub bricks: Option<scene_renderer::BrickPasses>,
}

/// The reference's segment length for a scene: its step, but no longer than a quarter voxel of
/// the longest axis, so the reference stays close to the integral it stands for.
pub fn reference_step(scene: &Scene, volume: &Volume) -> f64 {
    let quarter_voxel = 0.25 / f64::from(volume.dims().into_iter().max().unwrap_or(1));
    scene
        .render
        .sampling
        .step(volume.half_extent())
        .min(quarter_voxel)
}

/// The reference's options for `scene`: its background, shading, shadows and opaque quads, at
/// [`reference_step`], exact (no device precision, no table).
pub fn reference_options(scene: &Scene, volume: &Volume) -> ReferenceOptions {
    ReferenceOptions {
        step: reference_step(scene, volume),
        background: scene.render.background,
        shading: scene.shading.as_ref().map(ShadingModel::from),
        shadow: scene.shadow.as_ref().and_then(Shadow::light),
        opaque: scene.opaque.clone(),
        weight_precision: None,
        table_size: None,
        precomputed_gradients: false,
        pre_classified: (scene.classification == Classification::Pre).then_some(None),
        end_shift: 0.0,
        step_axis: None,
        phase: 0.0,
    }
}

/// Renders `scene` (whose volume is `volume`) with its method. `ctx` is needed for GPU methods.
pub fn render_scene(ctx: Option<&Context>, scene: &Scene, volume: &Volume) -> Result<Rendered> {
    let method = scene.render.method;
    if !method.row().runs_on_gpu() {
        let image = render_reference(
            volume,
            &scene.transfer,
            &scene.camera,
            scene.render.compositing,
            &reference_options(scene, volume),
        )?;
        return Ok(Rendered {
            image,
            gpu_ms: None,
            slices: None,
            method: Method::Reference,
            warnings: Vec::new(),
            resources: None,
            bricks: None,
        });
    }
    let ctx = ctx.ok_or_else(|| Error::invalid(format!("method {method} needs a GPU context")))?;
    let mut renderer = SceneRenderer::new(ctx, scene, volume)?;
    let report = renderer.render(&scene.camera)?;
    Ok(Rendered {
        image: renderer.read_image()?,
        gpu_ms: Some(report.timing.gpu_ms),
        slices: report.slices,
        method: renderer.method(),
        warnings: renderer.warnings().to_vec(),
        resources: Some(ctx.resources()),
        bricks: report.bricks,
    })
}

/// [`Scene::load_volume_with_warnings`], after refusing from the header alone (or the
/// synthetic size) a volume that `ctx`'s device cannot hold: larger than
/// `maxImageDimension3D` or its memory. Nothing is read or generated before that check.
pub fn load_volume_for(scene: &Scene, ctx: Option<&Context>) -> Result<(Volume, Vec<String>)> {
    match ctx {
        Some(_) => load_probed_volume(scene, ctx, &scene.probe_volume()?),
        None => scene.load_volume_with_warnings(),
    }
}

/// The brick size a volume of `dims` is kept in on `ctx`'s device, `None` for one 3D image:
/// `volume.bricks = true` always, `false` never, `"auto"` where an axis exceeds
/// `maxImageDimension3D` (docs/MODEL.md, "Bricks and levels").
pub fn bricks_for(scene: &Scene, ctx: &Context, dims: [u32; 3]) -> Option<BrickSize> {
    let largest = ctx.limits().max_image_dimension3_d;
    let bricked = match scene.bricks {
        Bricking::Always => true,
        Bricking::Never => false,
        Bricking::Auto => dims.iter().any(|&n| n > largest),
    };
    bricked.then_some(scene.brick_size)
}

/// The fewest slots a pool smaller than its volume may have: a budget that leaves fewer
/// beside the rest of the scene is refused.
pub const MIN_POOL_SLOTS: u64 = 8;

/// What a pool smaller than its volume leaves of the budget for what the footprint does not
/// list: uniform buffers, stand-ins, the allocator's rounding.
pub const POOL_RESERVE: u64 = 1 << 20;

/// How a volume of `dims` stored in `texel_bytes` a voxel is kept on `ctx`'s device: `None`
/// for one 3D image; bricks of a size with every brick in the pool (`None` slots) where the
/// memory budget holds them beside the rest of the scene; else the slots it leaves, the
/// volume then drawn in several passes over groups of bricks. Fewer than
/// [`MIN_POOL_SLOTS`] is [`Error::OutOfMemoryBudget`], naming the budget.
pub fn pool_plan(
    scene: &Scene,
    ctx: &Context,
    (dims, texel_bytes): ([u32; 3], u64),
) -> Result<Option<(BrickSize, Option<u64>)>> {
    let Some(size) = bricks_for(scene, ctx, dims) else {
        return Ok(None);
    };
    let largest = ctx.limits().max_image_dimension3_d;
    let table = crate::transfer::texture::table_size_for(ctx);
    let footprint = |slots| {
        footprint::scene_footprint(
            scene,
            (dims, Some((size, largest, slots))),
            texel_bytes,
            table,
        )
    };
    let available = ctx.available_bytes();
    if footprint(None).total() + POOL_RESERVE <= available {
        return Ok(Some((size, None)));
    }
    // One slot's bytes: its texels, what is derived per texel, and as much staging to load it.
    let one = footprint(Some(1));
    let slot_bytes = one.parts.iter().filter(|(role, _)| {
        matches!(
            role,
            Role::BrickPool | Role::GradientVolume | Role::ClassifiedVolume
        )
    });
    let slot_bytes: u64 = slot_bytes.map(|(_, b)| b).sum::<u64>() + one.part(Role::BrickPool);
    let rest = one.total()
        - one.part(Role::BrickPool)
        - one.part(Role::GradientVolume)
        - one.part(Role::ClassifiedVolume);
    let fits = available.saturating_sub(rest + POOL_RESERVE) / slot_bytes.max(1);
    // The slot grid rounds a count up to a near cube: the largest count whose grid fits.
    let count = crate::volume::bricks::BrickLayout::new(dims, size).levels()[0].count();
    let slots = (1..=fits.min(count)).rev().find(|&c| {
        crate::volume::bricks::pool_slots(c, size, largest)
            .is_some_and(|g| g.iter().map(|&n| u64::from(n)).product::<u64>() <= fits)
    });
    match slots {
        Some(slots) if slots >= MIN_POOL_SLOTS => Ok(Some((size, Some(slots)))),
        _ => Err(Error::OutOfMemoryBudget {
            what: format!(
                "a pool of {MIN_POOL_SLOTS} bricks of {}³ voxels beside the scene ({})",
                size.stored(),
                one.describe()
            ),
            needed: rest + POOL_RESERVE + MIN_POOL_SLOTS * slot_bytes,
            available,
            cap: ctx.memory_budget(),
        }),
    }
}

/// How the scene's `volume` is uploaded to `ctx`'s device: as bricks where [`bricks_for`]
/// says so, in a pool of the slots [`pool_plan`] gives.
pub fn upload_options(scene: &Scene, ctx: &Context, volume: &Volume) -> Result<UploadOptions> {
    let texel_bytes = crate::volume::texture::TexelEncoding::of_volume(volume).bytes;
    let plan = pool_plan(scene, ctx, (volume.dims(), texel_bytes))?;
    Ok(UploadOptions {
        bricks: plan.map(|(size, _)| size),
        pool_slots: plan.and_then(|(_, slots)| slots),
        ..UploadOptions::default()
    })
}

/// [`load_volume_for`] with the scene's [`Scene::probe_volume`] already read (a
/// command that also needs its files reads the header once).
pub fn load_probed_volume(
    scene: &Scene,
    ctx: Option<&Context>,
    probe: &Probe,
) -> Result<(Volume, Vec<String>)> {
    if let Some(ctx) = ctx {
        let encoding = probe.smallest_encoding();
        let name_file = |e: Error| match &scene.volume {
            VolumeSource::File(path) => Error::file(path, e),
            VolumeSource::Synthetic { .. } => e,
        };
        let plan = pool_plan(scene, ctx, (probe.dims, encoding.bytes))?;
        if plan.is_none() {
            crate::volume::texture::check_device_can_hold(ctx, probe.dims, &encoding)
                .map_err(name_file)?;
        }
        let largest = ctx.limits().max_image_dimension3_d;
        let footprint = footprint::scene_footprint(
            scene,
            (probe.dims, plan.map(|(size, slots)| (size, largest, slots))),
            encoding.bytes,
            crate::transfer::texture::table_size_for(ctx),
        );
        ctx.check_budget(
            &format!("the scene ({})", footprint.describe()),
            footprint.total(),
        )?;
    }
    scene.load_volume_with_warnings()
}

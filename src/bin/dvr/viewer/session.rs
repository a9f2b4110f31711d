//! The scene on the GPU, through dvr's embedding API as an engine uses it: the volume and
//! transfer table uploaded, a renderer built for the swapchain's format and size
//! (`build_renderer`, the same as `dvr render` builds) and the scene's `[[opaque]]` quads with
//! their depth. What a change needs is rebuilt then and what it no longer needs dropped: a
//! new volume only when its source or window changes, a new table when the transfer function
//! does, the renderer (and so its derived volumes, tables and intermediates) when anything it
//! was built for changes; a step change alone rebuilds nothing unless pre-integration's table
//! depends on it.

use dvr::ash::vk;
use dvr::camera::Camera;
use dvr::headless::offscreen::cmd_clear_target;
use dvr::headless::opaque_scene::{OpaqueScene, DEPTH_FORMAT};
use dvr::headless::scene_renderer::{build_renderer, frame_settings};
use dvr::model::Classification;
use dvr::render::{FramePlan, Renderer, TargetDesc, TargetView};
use dvr::scene::Scene;
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::view::DepthDirection;
use dvr::volume::texture::VolumeTexture;
use dvr::vulkan::Context;
use dvr::Result;

/// A scene's GPU objects for one target.
pub struct Session {
    /// What the objects below were built for.
    scene: Scene,
    desc: TargetDesc,
    // Declared before what they sample, so they are dropped first.
    renderer: Box<dyn Renderer>,
    opaque: Option<OpaqueScene>,
    warning: Option<String>,
    table: TransferTexture,
    texture: VolumeTexture,
    ctx: Context,
}

impl Session {
    /// Uploads `scene`'s volume and transfer function and builds its renderer for `desc`
    /// (whose depth format is set here: the opaque quads' when the scene has any).
    pub fn new(ctx: &Context, scene: &Scene, desc: TargetDesc) -> Result<Self> {
        let texture = upload_volume(ctx, scene)?;
        let table = TransferTexture::new(ctx, &scene.transfer, table_size_for(ctx))?;
        let (renderer, opaque, desc, warning) = build(ctx, scene, (&texture, &table), desc)?;
        Ok(Self {
            scene: scene.clone(),
            desc,
            renderer,
            opaque,
            warning,
            table,
            texture,
            ctx: ctx.clone(),
        })
    }

    /// Makes the objects fit `scene` and `desc`, rebuilding only what changed; on an error
    /// the session is as it was. The caller has waited for every frame using them.
    pub fn update(&mut self, scene: &Scene, desc: TargetDesc) -> Result<()> {
        let desc = with_depth(scene, desc);
        let volume_changed = scene.volume != self.scene.volume || scene.window != self.scene.window;
        let transfer_changed = scene.transfer != self.scene.transfer;
        let step_matters = scene.classification == Classification::PreIntegrated;
        let built_for = |s: &Scene| Scene {
            camera: Camera {
                width: 1,
                height: 1,
                ..self.scene.camera
            },
            render: dvr::scene::RenderSettings {
                sampling: if step_matters {
                    s.render.sampling
                } else {
                    self.scene.render.sampling
                },
                given: Vec::new(),
                ..s.render.clone()
            },
            warnings: Vec::new(),
            ..s.clone()
        };
        if built_for(scene) == built_for(&self.scene) {
            if desc == self.desc {
                self.scene = scene.clone();
                return Ok(());
            }
            // A new size alone: the renderer replaces its target-sized images, the quads get
            // a depth buffer of the size (no rebuild, docs/EMBEDDING.md "Targets").
            if desc
                == (TargetDesc {
                    extent: desc.extent,
                    ..self.desc
                })
            {
                let opaque = opaque_quads(&self.ctx, scene, &desc)?;
                self.renderer.resize(desc.extent)?;
                self.opaque = opaque;
                self.desc = desc;
                self.scene = scene.clone();
                return Ok(());
            }
        }
        let texture = volume_changed
            .then(|| upload_volume(&self.ctx, scene))
            .transpose()?;
        let table = transfer_changed
            .then(|| TransferTexture::new(&self.ctx, &scene.transfer, table_size_for(&self.ctx)))
            .transpose()?;
        let textures = (
            texture.as_ref().unwrap_or(&self.texture),
            table.as_ref().unwrap_or(&self.table),
        );
        let (renderer, opaque, desc, warning) = build(&self.ctx, scene, textures, desc)?;
        // The old renderer goes before the textures it sampled.
        self.renderer = renderer;
        self.opaque = opaque;
        if let Some(texture) = texture {
            self.texture = texture;
        }
        if let Some(table) = table {
            self.table = table;
        }
        self.desc = desc;
        self.warning = warning;
        self.scene = scene.clone();
        Ok(())
    }

    /// The method's warning, when the method that renders is not the one the scene names.
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    /// The volume's half extent in box units (what `Sampling::Slices` counts across).
    pub fn half_extent(&self) -> glam::DVec3 {
        self.texture.half_extent()
    }

    pub fn renderer(&self) -> &dyn Renderer {
        &*self.renderer
    }

    /// Records frame `frame_index` seen through `camera` into `cmd`: the background (and the
    /// opaque quads with their depth), then the volume over them.
    ///
    /// # Safety
    /// `cmd` records outside a rendering scope for the context's queue; `target` is in
    /// `COLOR_ATTACHMENT_OPTIMAL`, of the format and size the session was made for; the
    /// previous submission of `frame_index` has completed, and frames are submitted in the
    /// order they are recorded.
    pub unsafe fn cmd_record(
        &mut self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        target: &TargetView,
        camera: &Camera,
    ) -> Result<FramePlan> {
        let render = &self.scene.render;
        let settings = frame_settings(&self.scene, camera);
        let view = settings.view;
        // SAFETY: the caller's promise: the previous submission of `frame_index` completed.
        let plan = unsafe { self.renderer.prepare(frame_index, &settings)? };
        // SAFETY: upheld by the caller; the textures the renderer samples are this session's.
        unsafe {
            let target = match &self.opaque {
                Some(opaque) => {
                    opaque.cmd_draw(cmd, target, render.background, view.clip_from_box())
                }
                None => {
                    cmd_clear_target(self.ctx.device(), cmd, target, render.background);
                    *target
                }
            };
            self.renderer.cmd_draw(cmd, frame_index, &target, None)?;
        }
        Ok(plan)
    }
}

/// The volume of `scene` on the GPU (refused before reading when the device cannot hold it).
fn upload_volume(ctx: &Context, scene: &Scene) -> Result<VolumeTexture> {
    let (volume, warnings) = dvr::headless::load_volume_for(scene, Some(ctx))?;
    for warning in warnings {
        eprintln!("dvr: warning: {warning}");
    }
    let options = dvr::headless::upload_options(scene, ctx, &volume)?;
    let texture = VolumeTexture::upload(ctx, &volume, options)?;
    match texture.bricks() {
        Some(pool) if !pool.holds_every_brick() => Err(dvr::error::Error::invalid(format!(
            "the volume's {} bricks do not fit the memory budget (a pool of {}): dvr view draws a volume the budget holds whole until bricks stream; dvr render draws it in passes",
            pool.layout().levels()[0].count(),
            pool.capacity()
        ))),
        _ => Ok(texture),
    }
}

/// `desc` with the depth of `scene`'s opaque quads, when it has any.
fn with_depth(scene: &Scene, desc: TargetDesc) -> TargetDesc {
    TargetDesc {
        depth_format: (!scene.opaque.is_empty()).then_some(DEPTH_FORMAT),
        ..desc
    }
}

type Built = (
    Box<dyn Renderer>,
    Option<OpaqueScene>,
    TargetDesc,
    Option<String>,
);

fn build(
    ctx: &Context,
    scene: &Scene,
    textures: (&VolumeTexture, &TransferTexture),
    desc: TargetDesc,
) -> Result<Built> {
    let desc = with_depth(scene, desc);
    let opaque = opaque_quads(ctx, scene, &desc)?;
    let (renderer, warning) = build_renderer(ctx, scene, textures, &desc)?;
    Ok((renderer, opaque, desc, warning))
}

/// The scene's quads and a depth buffer of the target's size, when it has any.
fn opaque_quads(ctx: &Context, scene: &Scene, desc: &TargetDesc) -> Result<Option<OpaqueScene>> {
    (!scene.opaque.is_empty())
        .then(|| {
            OpaqueScene::new(
                ctx,
                &scene.opaque,
                desc.color_format,
                desc.extent,
                DepthDirection::Reversed,
            )
        })
        .transpose()
}

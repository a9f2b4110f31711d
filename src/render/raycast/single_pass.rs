//! Single-pass GPU ray casting (`method = "raycast"`).
//!
//! One full-screen triangle; each fragment builds its pixel's ray exactly as docs/MODEL.md §4 does,
//! intersects it with the box (the eye is the start for a camera inside), and marches front to
//! back in registers with segments that tile the span exactly, each sampled at its midpoint with
//! the opacity of its own length (docs/MODEL.md §2). Options, each built only when asked for:
//! - early ray termination at an opacity threshold (1 turns it off);
//! - empty-space skipping over a brick grid ([`crate::render::skipping`]);
//! - jittered ray starts, seeded so images are reproducible;
//! - Blinn-Phong shading with gradients on the fly or from a precomputed gradient volume.
//!
//! Under post-interpolative classification (without pre-integration), emission-absorption and
//! x-ray take the opacity of every segment but a ray's first and last, which are one step long,
//! from the step table ([`StepTable`]), rebuilt before a frame's draw when the step over the
//! opacity unit or the transfer table's contents changed: no `exp` per sample. Frames are then
//! to be submitted in the order they were recorded (what a host's frame loop does).

use ash::vk;

use super::{cast_uniforms, derived, CastOptions, CastUniforms};
use crate::error::Result;
use crate::model::{Compositing, Gradients, Method};
use crate::render::bindings::{Pass, SharedBindings};
use crate::render::composite::{cmd_enter_target, cmd_set_region, composite_blend, onto_target};
use crate::render::geometry::RenderGeometry;
use crate::render::renderer::{
    FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::render::renderer::{PassMarks, Recording};
use crate::render::skipping::{BrickGrid, DEFAULT_BRICK_SIZE};
use crate::render::Classify;
use crate::transfer::step_table::StepTable;
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::context::FrameSlots;
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::pipeline::{GraphicsDesc, Pipeline};
use crate::vulkan::Context;

/// Binding of the brick flags, when skipping.
const BRICK_FLAGS_BINDING: u32 = 3;
/// Binding of the step table (the transfer table where there is none).
const STEP_TABLE_BINDING: u32 = 13;
/// The caster's own bindings; the brick flags only when skipping.
const OWN_BINDINGS: [(u32, BindingKind); 2] = [
    (STEP_TABLE_BINDING, BindingKind::Sampled),
    (BRICK_FLAGS_BINDING, BindingKind::StorageBuffer),
];

/// The single-pass caster's shaders' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    ["common/fullscreen.vert", "raycast/raycast.frag#"]
        .map(|shader| SharedBindings::interface::<CastUniforms>(shader, &OWN_BINDINGS))
        .to_vec()
}

/// A single-pass ray caster for one volume, transfer table, set of options and target.
pub struct Raycaster {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    /// Declares frames complete and notes those recorded (`vulkan::retire`).
    slots: FrameSlots,
    ctx: Context,
    options: CastOptions,
    target: TargetDesc,
    bindings: SharedBindings,
    pipeline: Pipeline,
    bricks: Option<BrickGrid>,
    step_table: Option<StepTable>,
    geometry: RenderGeometry,
    /// Each prepared frame's step over the opacity unit, as its uniforms hold them.
    prepared: FramePlans<f32>,
}

impl Raycaster {
    pub fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        options: CastOptions,
        target: &TargetDesc,
    ) -> Result<Self> {
        target.validate(ctx)?;
        options.classify.check(options.compositing)?;
        let skipping = options.empty_space_skipping
            && matches!(
                options.compositing,
                Compositing::Under | Compositing::Over | Compositing::XRay
            );
        let gradients = options.shading.map(|(_, g)| g);
        let own = &OWN_BINDINGS[..if skipping { 2 } else { 1 }];
        let bindings = SharedBindings::new::<CastUniforms>(
            ctx,
            (volume, transfer),
            derived(&options),
            own,
            (target.frames_in_flight, "raycast"),
        )?;
        let step_table = if options.classify == Classify::Post
            && !options.compositing.is_extremum()
            && ctx
                .format_features(vk::Format::R32G32B32A32_SFLOAT)
                .contains(
                    vk::FormatFeatureFlags::STORAGE_IMAGE
                        | vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR,
                ) {
            Some(StepTable::new(ctx, transfer)?)
        } else {
            None
        };
        let (table_view, table_sampler) = match &step_table {
            Some(table) => (table.image().view(), table.sampler().raw()),
            None => (transfer.image().view(), transfer.sampler().raw()),
        };
        bindings.write_image(
            STEP_TABLE_BINDING,
            table_view,
            table_sampler,
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        let bricks = if skipping {
            let grid = BrickGrid::new(ctx, volume, transfer, DEFAULT_BRICK_SIZE)?;
            bindings.write_buffer(BRICK_FLAGS_BINDING, grid.flags());
            Some(grid)
        } else {
            None
        };
        let variant = match (skipping, gradients) {
            (false, None) => "plain",
            (false, Some(Gradients::OnTheFly)) => "shaded",
            (false, Some(Gradients::Precomputed)) => "shaded_gradients",
            (true, None) => "skip",
            (true, Some(Gradients::OnTheFly)) => "skip_shaded",
            (true, Some(Gradients::Precomputed)) => "skip_shaded_gradients",
        };
        let fragment = format!("raycast/raycast.frag#{variant}");
        let layouts = [bindings.layout()];
        let formats = [target.color_format];
        // One fragment per pixel: its blend is the composite onto the target.
        let mut constants =
            bindings.fragment_constants(options.compositing, target, Pass::OntoTarget);
        constants[4] = u32::from(step_table.is_some());
        let pipeline = Pipeline::graphics(
            ctx,
            &onto_target(
                GraphicsDesc {
                    fragment_constants: &constants,
                    ..GraphicsDesc::new(
                        "common/fullscreen.vert",
                        &fragment,
                        &layouts,
                        &formats,
                        composite_blend(options.compositing),
                    )
                },
                target,
            ),
        )?;
        Ok(Self {
            slots: FrameSlots::new(ctx),
            ctx: ctx.clone(),
            options,
            target: *target,
            bindings,
            pipeline,
            bricks,
            step_table,
            geometry: RenderGeometry::new(volume, transfer),
            prepared: FramePlans::new(target, "Raycaster"),
        })
    }

    /// The brick grid, when skipping is on.
    pub fn bricks(&self) -> Option<&BrickGrid> {
        self.bricks.as_ref()
    }

    /// The gradient volume, when shading uses precomputed gradients.
    pub fn gradients(&self) -> Option<&GradientVolume> {
        self.bindings.gradients.as_ref()
    }

    pub fn options(&self) -> &CastOptions {
        &self.options
    }

    /// What a frame records before its rays, outside a rendering scope: what follows a
    /// replaced table, the frame's bindings, the step table, the entry barrier. Returns the
    /// frame's set.
    ///
    /// # Safety
    /// As [`Renderer::cmd_draw`].
    unsafe fn cmd_before_rays(
        &self,
        cmd: vk::CommandBuffer,
        (frame_index, step_per_unit): (usize, f32),
        target: &TargetView,
    ) -> Result<vk::DescriptorSet> {
        // SAFETY: as this call's: outside a rendering scope, after the table's update.
        let set = unsafe {
            self.bindings
                .cmd_enter_frame(cmd, frame_index, target, (&self.slots, self))
        }?;
        // SAFETY: upheld by the caller.
        unsafe {
            if let Some(table) = &self.step_table {
                table.cmd_update(cmd, step_per_unit);
            }
            cmd_enter_target(self.ctx.device(), cmd, target);
        }
        Ok(set)
    }

    /// The rays, in a rendering scope on `target`.
    ///
    /// # Safety
    /// `cmd` records inside a scope on `target`, after [`Self::cmd_before_rays`] of this frame.
    unsafe fn cmd_rays(&self, cmd: vk::CommandBuffer, set: vk::DescriptorSet, target: &TargetView) {
        // A transfer function without opacity adds nothing anywhere: no ray is cast (the
        // all-zero table still cost 0.40x of a full one with skipping, each ray walking the
        // brick distances).
        if self.geometry.transparent() {
            return;
        }
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_set_region(device, cmd, target);
            self.pipeline.bind(cmd, &[set]);
            device.cmd_draw(cmd, 3, 1, 0, 0);
        }
    }
}

impl Renderer for Raycaster {
    fn method(&self) -> Method {
        Method::Raycast
    }

    fn target(&self) -> &TargetDesc {
        &self.target
    }

    unsafe fn prepare(&mut self, frame_index: usize, frame: &FrameSettings) -> Result<FramePlan> {
        // SAFETY: the caller's promise: the slot's previous submission completed.
        unsafe { self.slots.completed(frame_index) };
        let bricks = self.bricks.as_ref().map(|b| (b.grid(), b.brick_size()));
        let uniforms = cast_uniforms((&self.geometry, &self.target), &self.options, frame, bricks)?;
        self.bindings.write_uniforms(frame_index, &uniforms)?;
        // The step table's factor, in the single precision the uniforms give the shader.
        let step = frame.ray_step(self.geometry.half_extent)? as f32;
        let per_unit = (1.0 / self.geometry.opacity_unit()) as f32;
        self.prepared.set(frame_index, step * per_unit)?;
        Ok(FramePlan::default())
    }

    /// Blends every pixel's ray, premultiplied, over `target`.
    unsafe fn cmd_record(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        (target, marks): (&TargetView, Option<&PassMarks>),
        recording: Recording,
    ) -> Result<()> {
        let step_per_unit =
            self.prepared
                .for_recording(frame_index, (&self.target, target), recording)?;
        // SAFETY: upheld by the caller.
        unsafe {
            let set = if recording.before_last_pass() {
                self.cmd_before_rays(cmd, (frame_index, step_per_unit), target)?
            } else {
                self.bindings.set(frame_index)?
            };
            recording.cmd_last_pass(self.ctx.device(), cmd, target, (marks, "raycast"), || {
                self.cmd_rays(cmd, set, target)
            });
        }
        Ok(())
    }

    /// Nothing of the caster's own has the target's size: the rays follow the new extent
    /// from the next `prepare`.
    fn resize(&mut self, extent: vk::Extent2D) -> Result<()> {
        self.target = self.target.resized(&self.ctx, extent)?;
        self.prepared.clear();
        Ok(())
    }

    /// Reclassifies (pre-interpolative classification) and recomputes the brick flags.
    unsafe fn transfer_changed(&mut self) -> Result<()> {
        // SAFETY: forwarded from the caller.
        unsafe {
            self.bindings.transfer_changed()?;
            match &self.bricks {
                Some(grid) => grid.update_visibility(),
                None => Ok(()),
            }
        }
    }

    unsafe fn cmd_volume_changed(&self, cmd: vk::CommandBuffer) {
        // SAFETY: forwarded from the caller.
        unsafe {
            self.bindings.cmd_volume_changed(cmd);
            if let Some(grid) = &self.bricks {
                grid.cmd_volume_changed(cmd);
            }
        }
    }

    unsafe fn cmd_transfer_changed(&self, cmd: vk::CommandBuffer) {
        // SAFETY: forwarded from the caller.
        unsafe {
            self.bindings.cmd_transfer_changed(cmd);
            if let Some(grid) = &self.bricks {
                grid.cmd_update_visibility(cmd);
            }
        }
    }
}

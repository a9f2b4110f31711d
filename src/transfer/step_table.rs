//! The step table of the single-pass ray caster (docs/MODEL.md §2, "The step table"): the
//! transfer table with each entry's optical depth turned into the opacity of one segment of the
//! frame's step, so that the segments between a ray's first and last (all exactly one step
//! long) take their opacity from a lookup instead of an `exp`. A compute shader builds it from
//! the transfer table, again when the transfer table's contents or the step over the opacity
//! unit changed (recorded by the ray caster before its frame's draw, so a host's
//! `TransferTexture::cmd_update` reaches it without further calls).

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use ash::vk;

use super::texture::TransferTexture;
use super::ParamsPush;
use crate::error::Result;
use crate::vulkan::interface::push_bytes;
use crate::vulkan::voxel_pass::{VoxelPass, VoxelPassDesc};
use crate::vulkan::Role;
use crate::vulkan::{Context, Image, ImageDesc, Sampler};

const FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
pub(super) const SHADER: &str = "classify/step_table.comp";

/// The table, the pass that builds it, and what it holds now.
pub struct StepTable {
    pass: VoxelPass,
    sampler: Sampler,
    entries: u32,
    /// The transfer table's replacement count, which its updates advance.
    transfer_generation: Arc<AtomicU64>,
    /// The transfer table's generation and the step over the opacity unit (f32 bits, as the
    /// shaders multiply them) that the last recorded build was for; `None` before the first.
    built_for: Cell<Option<(u64, u32)>>,
}

impl StepTable {
    /// The table for `transfer` (as many entries), not built yet: the first frame builds it.
    pub fn new(ctx: &Context, transfer: &TransferTexture) -> Result<Self> {
        let pass = VoxelPass::new(
            ctx,
            &VoxelPassDesc {
                shader: SHADER,
                local_size: [64, 1, 1],
                inputs: &[(transfer.image().view(), transfer.sampler().raw())],
                output: ImageDesc::new_1d(FORMAT, transfer.size()).role(Role::StepTable),
                push_bytes: push_bytes::<ParamsPush>(),
                name: "step table",
            },
        )?;
        Ok(Self {
            pass,
            sampler: Sampler::linear_clamp(ctx, "step table sampler")?,
            entries: transfer.size(),
            transfer_generation: transfer.shared_generation(),
            built_for: Cell::new(None),
        })
    }

    /// Records a rebuild into `cmd` if the last recorded build was not of steps of
    /// `step_per_unit` (the step over the opacity unit, in the shaders' single precision)
    /// through the transfer table's current contents.
    ///
    /// # Safety
    /// `cmd` is recording on this table's device outside a rendering scope, after the
    /// transfer table's latest update, and command buffers recorded with this table are
    /// submitted in the order they were recorded, none dropped unsubmitted (the last build
    /// recorded is the one the next frame finds); the transfer table it was made from and
    /// this table outlive the commands.
    pub unsafe fn cmd_update(&self, cmd: vk::CommandBuffer, step_per_unit: f32) {
        let wanted = (
            self.transfer_generation.load(Ordering::Relaxed),
            step_per_unit.to_bits(),
        );
        if self.built_for.get() == Some(wanted) {
            return;
        }
        let push = ParamsPush {
            params: [step_per_unit, 0.0, 0.0, 0.0],
        };
        // SAFETY: upheld by the caller.
        unsafe { self.pass.cmd_run(cmd, &push) };
        self.built_for.set(Some(wanted));
    }

    pub fn image(&self) -> &Image {
        self.pass.image()
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// Bytes of device memory the table takes (RGBA32F).
    pub fn gpu_bytes(&self) -> u64 {
        u64::from(self.entries) * 16
    }
}

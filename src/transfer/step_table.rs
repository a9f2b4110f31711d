//! The step table of the single-pass ray caster (docs/MODEL.md §2, "The step table"): the
//! transfer table with each entry's optical depth turned into the opacity of one segment of the
//! frame's step, so that the segments between a ray's first and last (all exactly one step
//! long) take their opacity from a lookup instead of an `exp`. A compute shader builds it from
//! the transfer table, again when the transfer function or the step over the opacity unit
//! changes (recorded by the ray caster before its frame's draw).

use std::cell::Cell;

use ash::vk;

use super::texture::TransferTexture;
use crate::error::Result;
use crate::vulkan::voxel_pass::{VoxelPass, VoxelPassDesc};
use crate::vulkan::{Context, Image, ImageDesc, Sampler};

const FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// The table, the pass that builds it, and what it holds now.
pub struct StepTable {
    pass: VoxelPass,
    sampler: Sampler,
    entries: u32,
    /// The step over the opacity unit (f32 bits, as the shaders multiply them) the table was
    /// built for; `None` before the first build and after a transfer-function change.
    built_for: Cell<Option<u32>>,
}

impl StepTable {
    /// The table for `transfer` (as many entries), not built yet: the first frame builds it.
    pub fn new(ctx: &Context, transfer: &TransferTexture) -> Result<Self> {
        let pass = VoxelPass::new(
            ctx,
            &VoxelPassDesc {
                shader: "classify/step_table.comp",
                local_size: [64, 1, 1],
                inputs: &[(transfer.image().view(), transfer.sampler().raw())],
                output: ImageDesc::new_1d(FORMAT, transfer.size()),
                push_bytes: 16,
                name: "step table",
            },
        )?;
        Ok(Self {
            pass,
            sampler: Sampler::linear_clamp(ctx, "step table sampler")?,
            entries: transfer.size(),
            built_for: Cell::new(None),
        })
    }

    /// Records a rebuild into `cmd` if the table does not hold steps of `step_per_unit` (the
    /// step over the opacity unit, in the shaders' single precision) of the current transfer
    /// function.
    ///
    /// # Safety
    /// `cmd` is recording on this table's device outside a rendering scope and is submitted
    /// in order with the frames that sample the table; the transfer table it was made from and
    /// this table outlive the commands.
    pub unsafe fn cmd_update(&self, cmd: vk::CommandBuffer, step_per_unit: f32) {
        if self.built_for.get() == Some(step_per_unit.to_bits()) {
            return;
        }
        let push: Vec<u8> = [step_per_unit, 0.0, 0.0, 0.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        // SAFETY: upheld by the caller.
        unsafe { self.pass.cmd_run(cmd, &push) };
        self.built_for.set(Some(step_per_unit.to_bits()));
    }

    /// Marks the table stale after a transfer-function change: the next frame rebuilds it.
    pub fn transfer_changed(&self) {
        self.built_for.set(None);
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

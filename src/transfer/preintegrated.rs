//! The pre-integration table of pre-integrated classification (Engel, Kraus and Ertl 2001;
//! docs/MODEL.md §3): over (scalar at a segment's front, scalar at its back), the exact colour
//! and optical depth of a segment of one length along which the scalar runs linearly, through
//! the transfer table. A compute shader builds it (RGBA32F, 256x256) with sub-steps as fine as
//! the transfer table's entries (up to 4096 per unit of s), again whenever the transfer function changes.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use ash::vk;

use super::texture::TransferTexture;
use super::ParamsPush;
use crate::error::{Error, Result};
use crate::vulkan::interface::push_bytes;
use crate::vulkan::voxel_pass::{VoxelPass, VoxelPassDesc};
use crate::vulkan::Role;
use crate::vulkan::{Context, Image, ImageDesc, Sampler};

const FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// Entries along each scalar axis.
pub const TABLE_SIZE: u32 = 256;

/// Bytes of device memory the table takes (RGBA32F).
pub const TABLE_BYTES: u64 = TABLE_SIZE as u64 * TABLE_SIZE as u64 * 16;

pub(super) const SHADER: &str = "classify/preintegrate.comp";

/// The table for segments of `length` (box units), and the pass that builds it.
pub struct PreintegrationTable {
    pass: VoxelPass,
    sampler: Sampler,
    length: f64,
    transfer_size: u32,
    /// The transfer table's opacity unit, which follows its updates.
    opacity_unit: Arc<AtomicU64>,
}

/// The most midpoint sub-steps per unit of `s` an entry integrates with: the table's entries
/// where it has up to 4096 (finer would cost a longer rebuild on every transfer-function change
/// for a 256x256 table that cannot hold the detail).
const MAX_SUBSTEPS_PER_UNIT: u32 = 4096;

impl PreintegrationTable {
    /// Builds the table of `transfer` for segments of `length` box units, submitting and
    /// waiting.
    pub fn compute(ctx: &Context, transfer: &TransferTexture, length: f64) -> Result<Self> {
        if !(length > 0.0 && length.is_finite()) {
            return Err(Error::invalid(format!(
                "a pre-integration table's segment length {length} must be positive and finite"
            )));
        }
        let pass = VoxelPass::new(
            ctx,
            &VoxelPassDesc {
                shader: SHADER,
                local_size: [8, 8, 1],
                inputs: &[(transfer.image().view(), transfer.sampler().raw())],
                output: ImageDesc::new_2d(FORMAT, [TABLE_SIZE, TABLE_SIZE])
                    .role(Role::PreintegrationTable),
                push_bytes: push_bytes::<ParamsPush>(),
                name: "pre-integration table",
            },
        )?;
        let table = Self {
            pass,
            sampler: Sampler::linear_clamp(ctx, "pre-integration sampler")?,
            length,
            transfer_size: transfer.size(),
            opacity_unit: transfer.shared_opacity_unit(),
        };
        // SAFETY: the table is borrowed and everything else is ours until the wait ends.
        unsafe { table.pass.run(&table.push())? };
        Ok(table)
    }

    /// The pass's push constants for the transfer table's opacity unit now.
    fn push(&self) -> ParamsPush {
        let unit = f64::from_bits(self.opacity_unit.load(Ordering::Relaxed));
        ParamsPush {
            params: [
                (self.length / unit) as f32,
                self.transfer_size as f32,
                self.transfer_size.min(MAX_SUBSTEPS_PER_UNIT) as f32,
                0.0,
            ],
        }
    }

    /// Records the table's rebuild into `cmd` (after the transfer table's update, before the
    /// frame's draws).
    ///
    /// # Safety
    /// `cmd` is recording on this table's device outside a rendering scope; the transfer table
    /// it was made from and this table outlive the commands.
    pub unsafe fn cmd_rebuild(&self, cmd: vk::CommandBuffer) {
        // SAFETY: upheld by the caller.
        unsafe { self.pass.cmd_run(cmd, &self.push()) };
    }

    /// Rebuilds and waits (the headless path after a table update).
    ///
    /// # Safety
    /// The transfer table is alive, and no other thread submits to the context's queue
    /// meanwhile.
    pub unsafe fn rebuild(&self) -> Result<()> {
        // SAFETY: upheld by the caller.
        unsafe { self.pass.run(&self.push()) }
    }

    pub fn image(&self) -> &Image {
        self.pass.image()
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// The segment length (box units) the table holds.
    pub fn length(&self) -> f64 {
        self.length
    }

    /// Bytes of device memory the table takes.
    pub fn gpu_bytes(&self) -> u64 {
        TABLE_BYTES
    }
}

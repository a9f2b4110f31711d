//! The transfer table built on the GPU from the function's pieces (docs/MODEL.md §2, "Updating
//! the table"): what a host's `TransferTexture::cmd_update` records, so that an update costs
//! the CPU a few bytes per control point rather than 16384 entries. The CPU writes the pieces
//! (each run of entries one segment, or the first or last point, fills) after the table's
//! texels in the staging slot; a compute pass writes the texels in front of them, and the
//! slot's copy into the table image follows as for any upload.

use std::ops::Range;

use ash::vk;

use super::{Span, TransferFunction};
use crate::error::Result;
use crate::vulkan::barrier::cmd_memory_barrier;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::pipeline::Pipeline;
use crate::vulkan::{Access, Buffer, Context};

pub(super) const SHADER: &str = "classify/transfer_table.comp";
/// Words per piece in the slot (`shaders/classify/transfer_table.comp`'s layout).
const PIECE_WORDS: usize = 16;
/// Pieces the staging slots hold room for beyond the table (64 KiB): a function of more
/// control points is built on the CPU instead.
pub(super) const MAX_PIECES: usize = 4096;
/// The shader's workgroup size.
const LOCAL_SIZE: u32 = 64;

gpu_block! {
    /// The push constants of `shaders/classify/transfer_table.comp`.
    pub(crate) struct TablePush {
        /// Entries, pieces, the pieces' first word in the slot, 1 for half-float texels.
        pub(crate) shape: [u32; 4],
        /// The depth stored for `a = 1`, then unused.
        pub(crate) opaque: [f32; 4],
    }
}

const BINDINGS: [(u32, BindingKind); 1] = [(0, BindingKind::StorageBuffer)];

/// The pass's interface, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> crate::vulkan::interface::ShaderInterface {
    crate::vulkan::interface::ShaderInterface::compute(SHADER, &[BindingKind::StorageBuffer])
        .push::<TablePush>()
}

/// The bytes a staging slot needs for a table of `table_bytes` and its pieces.
pub(super) fn slot_bytes(table_bytes: u64) -> u64 {
    table_bytes + (MAX_PIECES * PIECE_WORDS * 4) as u64
}

/// The pipeline and a descriptor set per frame slot (pointed at that frame's staging slot as
/// each update is recorded).
pub(super) struct TableBuild {
    ctx: Context,
    pipeline: Pipeline,
    sets: Vec<DescriptorSet>,
}

impl TableBuild {
    pub(super) fn new(ctx: &Context, frames_in_flight: u32) -> Result<Self> {
        let sets = (0..frames_in_flight.max(1))
            .map(|frame| {
                let name = format!("transfer table build, frame {frame}");
                DescriptorSet::with_bindings(ctx, &BINDINGS, vk::ShaderStageFlags::COMPUTE, &name)
            })
            .collect::<Result<Vec<_>>>()?;
        let pipeline =
            Pipeline::compute(ctx, SHADER, &[sets[0].layout()], push_bytes::<TablePush>())?;
        Ok(Self {
            ctx: ctx.clone(),
            pipeline,
            sets,
        })
    }

    /// Writes `tf`'s pieces for a table of `entries` after its `table_bytes` in `slot`, and
    /// returns their count; `None` when they do not fit (the CPU builds the table then).
    pub(super) fn write_pieces(
        slot: &mut [u8],
        tf: &TransferFunction,
        entries: u32,
        table_bytes: usize,
    ) -> Option<u32> {
        let room = slot.len().checked_sub(table_bytes)? / (PIECE_WORDS * 4);
        if tf.points().len() + 1 > room.min(MAX_PIECES) {
            return None;
        }
        let words: &mut [u32] = bytemuck::try_cast_slice_mut(&mut slot[table_bytes..]).ok()?;
        let last_entry = f64::from(entries - 1);
        let mut count = 0;
        tf.for_each_span(entries, |range: Range<usize>, span| {
            if range.is_empty() {
                return;
            }
            // Start and end in entries, and the inverse width (0: a constant piece).
            let (from, to, [start, end], inverse_width) = match span {
                Span::Constant(rgba) => (rgba, rgba, [0.0; 2], 0.0),
                Span::Linear(p0, p1) => (
                    p0.rgba,
                    p1.rgba,
                    [p0.x * last_entry, p1.x * last_entry],
                    1.0 / ((p1.x - p0.x) * last_entry),
                ),
            };
            let (start_whole, end_whole) = (start.floor(), end.floor());
            let floats = [
                from[0],
                from[1],
                from[2],
                from[3],
                to[0],
                to[1],
                to[2],
                to[3],
                1.0 - from[3],
                start - start_whole,
                end - end_whole,
                inverse_width,
            ];
            let piece = &mut words[count * PIECE_WORDS..(count + 1) * PIECE_WORDS];
            for (word, value) in piece.iter_mut().zip(floats) {
                *word = (value as f32).to_bits();
            }
            piece[12] = range.start as u32;
            piece[13] = start_whole as u32;
            piece[14] = end_whole as u32;
            piece[15] = ((1.0 - to[3]) as f32).to_bits();
            count += 1;
        });
        Some(count as u32)
    }

    /// Records the pass writing the table's `entries` texels (half floats if `half`, depth
    /// `opaque` for `a = 1`) at the start of `slot` from its `pieces`, then makes them visible
    /// to the slot's copy.
    ///
    /// # Safety
    /// `cmd` is recording outside a rendering scope; the frame that last used frame slot
    /// `frame` has completed; `slot` holds the pieces and outlives the commands.
    pub(super) unsafe fn cmd_build(
        &mut self,
        cmd: vk::CommandBuffer,
        (frame, slot): (usize, &Buffer),
        (entries, pieces, table_bytes): (u32, u32, usize),
        (half, opaque): (bool, f32),
    ) -> Result<()> {
        while self.sets.len() <= frame {
            let name = format!("transfer table build, frame {}", self.sets.len());
            let set = DescriptorSet::with_bindings(
                &self.ctx,
                &BINDINGS,
                vk::ShaderStageFlags::COMPUTE,
                &name,
            )?;
            self.sets.push(set);
        }
        let set = &self.sets[frame];
        set.write_buffer(0, slot);
        let push = TablePush {
            shape: [entries, pieces, (table_bytes / 4) as u32, u32::from(half)],
            opaque: [opaque, 0.0, 0.0, 0.0],
        };
        let device = self.ctx.device();
        // SAFETY: upheld by the caller; the set and pipeline are this pass's own.
        unsafe {
            self.pipeline.bind(cmd, &[set.raw()]);
            self.pipeline.push_constants(cmd, &push);
            device.cmd_dispatch(cmd, entries.div_ceil(LOCAL_SIZE), 1, 1);
            cmd_memory_barrier(
                device,
                cmd,
                Access::ComputeStorageWrite,
                Access::TransferRead,
            );
        }
        Ok(())
    }
}

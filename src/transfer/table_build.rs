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
/// Pieces the staging slots hold room for beyond the table (256 KiB): a function of more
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

/// The build's descriptor set for frame slot `frame`.
fn build_set(ctx: &Context, frame: usize) -> Result<DescriptorSet> {
    let name = format!("transfer table build, frame {frame}");
    DescriptorSet::with_bindings(ctx, &BINDINGS, vk::ShaderStageFlags::COMPUTE, &name)
}

/// The bytes a staging slot needs for a table of `table_bytes` and its pieces.
pub(super) fn slot_bytes(table_bytes: u64) -> u64 {
    table_bytes + (MAX_PIECES * PIECE_WORDS * 4) as u64
}

/// The pipeline and a descriptor set per frame slot, pointed at the staging slot the frame's
/// last update used (rewritten only for another buffer: a set bound in a command buffer
/// still recording must not change).
pub(super) struct TableBuild {
    ctx: Context,
    pipeline: Pipeline,
    sets: Vec<(DescriptorSet, vk::Buffer)>,
}

impl TableBuild {
    pub(super) fn new(ctx: &Context, frames_in_flight: u32) -> Result<Self> {
        let sets = (0..frames_in_flight.max(1) as usize)
            .map(|frame| Ok((build_set(ctx, frame)?, vk::Buffer::null())))
            .collect::<Result<Vec<_>>>()?;
        let layouts = [sets[0].0.layout()];
        let pipeline = Pipeline::compute(ctx, SHADER, &layouts, push_bytes::<TablePush>())?;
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
        // As `TransferFunction::for_each_span` places entry `i`, at `s = i step`.
        let step = 1.0 / last_entry;
        let mut count = 0;
        tf.for_each_span(entries, |range: Range<usize>, span| {
            if range.is_empty() {
                return;
            }
            // The piece's first and last entries, how far (in entries) the first lies past
            // the segment's start and the last short of its end, measured in `s` as the CPU's
            // walk measures `s - x` (so each keeps its relative precision, however close an
            // entry lies to a point), and the inverse width in entries (0: a constant piece).
            let (first, last) = (range.start, range.end - 1);
            let at = |i: usize| f64::from(i as u32) * step;
            let (from, to, [past_start, short_of_end], inverse_width) = match span {
                Span::Constant(rgba) => (rgba, rgba, [0.0; 2], 0.0),
                Span::Linear(p0, p1) => (
                    p0.rgba,
                    p1.rgba,
                    [
                        (at(first) - p0.x) * last_entry,
                        (p1.x - at(last)) * last_entry,
                    ],
                    1.0 / ((p1.x - p0.x) * last_entry),
                ),
            };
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
                past_start,
                short_of_end,
                inverse_width,
            ];
            let piece = &mut words[count * PIECE_WORDS..(count + 1) * PIECE_WORDS];
            for (word, value) in piece.iter_mut().zip(floats) {
                *word = (value as f32).to_bits();
            }
            piece[12] = first as u32;
            piece[13] = last as u32;
            piece[14] = ((1.0 - to[3]) as f32).to_bits();
            piece[15] = 0;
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
            let set = build_set(&self.ctx, self.sets.len())?;
            self.sets.push((set, vk::Buffer::null()));
        }
        let (set, bound) = &mut self.sets[frame];
        if *bound != slot.raw() {
            set.write_buffer(0, slot);
            *bound = slot.raw();
        }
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

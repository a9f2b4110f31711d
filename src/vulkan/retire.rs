//! Deferred destruction, keyed by the host's frames (the deletion queue kajiya and Granite
//! keep).
//!
//! A host records the library's commands into its own frames, several in flight at once, and
//! submits them when it likes. An image, buffer, pipeline or descriptor pool dropped in
//! between may still be named by a frame that is recorded and not yet complete, or not yet
//! submitted at all. So a drop does not destroy: the handles wait here until every frame slot
//! that recorded commands before the drop has been declared complete, by a renderer's
//! `prepare` of that slot (its precondition) or by [`Context::frame_completed`]. Where no
//! slot has recorded since it was last declared complete (every headless use: the library's
//! own command buffers are submitted and waited for before their recording returns), what is
//! dropped is destroyed at once, as before.
//!
//! A frame slot is the host's frame index, the same for every renderer and texture of one
//! context. What still waits when the context goes is destroyed after the device is idle.

use std::collections::BTreeSet;
use std::sync::Mutex;

use ash::vk;
use gpu_allocator::vulkan::{Allocation, Allocator};

use super::ledger::Ledger;
use super::Context;
use crate::error::{Error, Result};

/// One handle to destroy (or allocation to free, or ledger entry to remove) once no frame in
/// flight can name it.
pub(crate) enum Retired {
    Image(vk::Image),
    ImageView(vk::ImageView),
    Buffer(vk::Buffer),
    Memory(Allocation),
    DescriptorPool(vk::DescriptorPool),
    DescriptorSetLayout(vk::DescriptorSetLayout),
    Pipeline(vk::Pipeline),
    PipelineLayout(vk::PipelineLayout),
    QueryPool(vk::QueryPool),
    Sampler(vk::Sampler),
    /// The ledger's record of a resource, removed when its memory is freed.
    LedgerResource(u64),
    /// The ledger's record of a pipeline.
    LedgerPipeline(u64),
}

/// The frame slots with commands in flight, and what waits for them.
#[derive(Default)]
pub(crate) struct Retirement {
    /// Slots that recorded commands since they were last declared complete.
    open: BTreeSet<usize>,
    /// Each batch of retired handles with the slots it still waits for.
    waiting: Vec<(BTreeSet<usize>, Vec<Retired>)>,
    /// The library's own one-shot command buffers being recorded: what they record is
    /// complete before their recording returns, so it opens no slot.
    own_commands: Vec<vk::CommandBuffer>,
}

impl Retirement {
    /// Keeps `handles` until the open slots complete; returns them when none is open.
    fn retire(&mut self, handles: Vec<Retired>) -> Option<Vec<Retired>> {
        if self.open.is_empty() {
            return Some(handles);
        }
        self.waiting.push((self.open.clone(), handles));
        None
    }

    fn recorded(&mut self, cmd: vk::CommandBuffer, slot: usize) {
        if !self.own_commands.contains(&cmd) {
            self.open.insert(slot);
        }
    }

    /// Closes `slot`; returns what waited for it alone.
    fn completed(&mut self, slot: usize) -> Vec<Retired> {
        self.open.remove(&slot);
        let mut free = Vec::new();
        self.waiting.retain_mut(|(slots, handles)| {
            slots.remove(&slot);
            if slots.is_empty() {
                free.append(handles);
            }
            !slots.is_empty()
        });
        free
    }

    /// Everything still waiting (the device being idle).
    pub(crate) fn drain(&mut self) -> Vec<Retired> {
        self.open.clear();
        self.waiting
            .drain(..)
            .flat_map(|(_, handles)| handles)
            .collect()
    }
}

/// Destroys `handles` in order (views before their images, memory after what it backs).
///
/// # Safety
/// No command buffer that names them is pending or will be submitted, and each handle was made
/// on `device` (each allocation by `allocator`).
pub(crate) unsafe fn destroy(
    device: &ash::Device,
    allocator: &Mutex<Allocator>,
    ledger: &Mutex<Ledger>,
    handles: Vec<Retired>,
) {
    for handle in handles {
        // SAFETY: forwarded from the caller.
        unsafe {
            match handle {
                Retired::Image(raw) => device.destroy_image(raw, None),
                Retired::ImageView(raw) => device.destroy_image_view(raw, None),
                Retired::Buffer(raw) => device.destroy_buffer(raw, None),
                Retired::DescriptorPool(raw) => device.destroy_descriptor_pool(raw, None),
                Retired::DescriptorSetLayout(raw) => {
                    device.destroy_descriptor_set_layout(raw, None)
                }
                Retired::Pipeline(raw) => device.destroy_pipeline(raw, None),
                Retired::PipelineLayout(raw) => device.destroy_pipeline_layout(raw, None),
                Retired::QueryPool(raw) => device.destroy_query_pool(raw, None),
                Retired::Sampler(raw) => device.destroy_sampler(raw, None),
                // A poisoned lock leaks rather than panics in a drop.
                Retired::Memory(allocation) => {
                    if let Ok(mut allocator) = allocator.lock() {
                        let _ = allocator.free(allocation);
                    }
                }
                Retired::LedgerResource(id) => {
                    if let Ok(mut ledger) = ledger.lock() {
                        ledger.remove_resource(id);
                    }
                }
                Retired::LedgerPipeline(id) => {
                    if let Ok(mut ledger) = ledger.lock() {
                        ledger.remove_pipeline(id);
                    }
                }
            }
        }
    }
}

impl Context {
    /// Destroys `handles` now, or once every frame slot with commands in flight has completed.
    pub(crate) fn retire(&self, handles: Vec<Retired>) {
        let now = match self.shared.retirement.lock() {
            Ok(mut retirement) => retirement.retire(handles),
            // Poisoned: leak rather than destroy what a frame may use.
            Err(_) => None,
        };
        if let Some(handles) = now {
            // SAFETY: no slot has commands in flight, so nothing pending names them; they
            // were made on this context.
            unsafe { self.destroy_now(handles) };
        }
    }

    /// Notes that `cmd` records commands of frame slot `slot`: what is dropped from now on
    /// waits for that slot to complete (unless `cmd` is one of the library's own one-shot
    /// command buffers).
    pub(crate) fn frame_recorded(&self, cmd: vk::CommandBuffer, slot: usize) {
        if let Ok(mut retirement) = self.shared.retirement.lock() {
            retirement.recorded(cmd, slot);
        }
    }

    /// Declares frame slot `slot` complete: every command buffer recorded with it so far has
    /// been submitted and has completed on the GPU. What was dropped while it was in flight,
    /// and waits for no other slot, is destroyed. A renderer's `prepare` of the slot declares
    /// it; a host that records only textures' updates in a frame declares it here.
    ///
    /// # Safety
    /// Every command buffer recorded with frame slot `slot` before this call has been
    /// submitted and its execution has completed.
    pub unsafe fn frame_completed(&self, slot: usize) {
        let free = match self.shared.retirement.lock() {
            Ok(mut retirement) => retirement.completed(slot),
            Err(_) => Vec::new(),
        };
        // SAFETY: the slots they waited for completed (the caller's promise).
        unsafe { self.destroy_now(free) };
    }

    /// How many handles wait for frames in flight to complete.
    pub fn deferred_destructions(&self) -> usize {
        self.shared
            .retirement
            .lock()
            .map_or(0, |r| r.waiting.iter().map(|(_, h)| h.len()).sum())
    }

    /// Marks `cmd` as the library's own while `record` records into it.
    pub(crate) fn recording_own<T>(&self, cmd: vk::CommandBuffer, record: impl FnOnce() -> T) -> T {
        if let Ok(mut retirement) = self.shared.retirement.lock() {
            retirement.own_commands.push(cmd);
        }
        let value = record();
        if let Ok(mut retirement) = self.shared.retirement.lock() {
            retirement.own_commands.retain(|&own| own != cmd);
        }
        value
    }

    /// # Safety
    /// As [`destroy`]: nothing pending or to be submitted names `handles`.
    unsafe fn destroy_now(&self, handles: Vec<Retired>) {
        if handles.is_empty() {
            return;
        }
        let shared = &self.shared;
        // SAFETY: forwarded from the caller; the handles were made on this context.
        unsafe { destroy(&shared.device, shared.allocator(), &shared.ledger, handles) };
    }
}

/// A renderer's part in the frame slots: its `prepare` of a slot declares the slot's previous
/// frame complete, and its `cmd_draw` opens the slot.
pub(crate) struct FrameSlots(Context);

impl FrameSlots {
    pub(crate) fn new(ctx: &Context) -> Self {
        Self(ctx.clone())
    }

    /// Declares `slot` (below `frames_in_flight`) complete.
    ///
    /// # Safety
    /// As [`Context::frame_completed`].
    pub(crate) unsafe fn completed(&self, slot: usize, frames_in_flight: u32) -> Result<()> {
        if slot >= frames_in_flight as usize {
            return Err(Error::invalid(format!(
                "frame index {slot} is not below the {frames_in_flight} frames in flight"
            )));
        }
        // SAFETY: forwarded from the caller.
        unsafe { self.0.frame_completed(slot) };
        Ok(())
    }

    pub(crate) fn recorded(&self, cmd: vk::CommandBuffer, slot: usize) {
        self.0.frame_recorded(cmd, slot);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ash::vk::Handle;

    fn sampler(n: u64) -> Retired {
        Retired::Sampler(vk::Sampler::from_raw(n))
    }

    fn freed(handles: &[Retired]) -> Vec<u64> {
        handles
            .iter()
            .map(|h| match h {
                Retired::Sampler(s) => s.as_raw(),
                _ => 0,
            })
            .collect()
    }

    #[test]
    fn a_drop_waits_for_the_slots_recorded_before_it() {
        let mut r = Retirement::default();
        let host = vk::CommandBuffer::from_raw(1);
        assert_eq!(
            freed(&r.retire(vec![sampler(10)]).expect("nothing open")),
            [10]
        );
        r.recorded(host, 0);
        r.recorded(host, 1);
        assert!(r.retire(vec![sampler(11)]).is_none());
        assert!(r.completed(0).is_empty(), "slot 1 is still in flight");
        // Slot 0 records again: what was dropped before does not wait for that.
        r.recorded(host, 0);
        assert_eq!(freed(&r.completed(1)), [11]);
        assert!(
            r.retire(vec![sampler(12)]).is_none(),
            "slot 0 is open again"
        );
        assert_eq!(freed(&r.drain()), [12]);
    }

    #[test]
    fn the_librarys_own_commands_open_no_slot() {
        let mut r = Retirement::default();
        let own = vk::CommandBuffer::from_raw(7);
        r.own_commands.push(own);
        r.recorded(own, 0);
        assert!(r.retire(vec![sampler(1)]).is_some());
    }
}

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
    /// Whether [`Self::stalled_warning`] has been given.
    warned: bool,
}

/// How many waiting handles make a debug build say that frames seem never to complete: far
/// more than a few frames in flight drop (a renderer is a few dozen handles).
pub(crate) const STALLED: usize = 4096;

impl Retirement {
    /// Keeps `handles` until the open slots complete; returns them when none is open.
    pub(crate) fn retire(&mut self, handles: Vec<Retired>) -> Option<Vec<Retired>> {
        if self.open.is_empty() {
            return Some(handles);
        }
        self.waiting.push((self.open.clone(), handles));
        None
    }

    /// The line a debug build prints, once, when [`STALLED`] handles wait: a host that stopped
    /// declaring its frames complete keeps everything it drops until the context goes (a
    /// leak, not a use after free), which the library cannot otherwise tell apart from a long
    /// frame.
    pub(crate) fn stalled_warning(&mut self) -> Option<String> {
        let waiting = self.waiting();
        if self.warned || waiting < STALLED {
            return None;
        }
        self.warned = true;
        Some(format!(
            "[dvr] {waiting} dropped Vulkan objects wait for frame slots {:?}, which no prepare or Context::frame_completed has declared complete since: they are kept until the context goes",
            self.open
        ))
    }

    pub(crate) fn recorded(&mut self, cmd: vk::CommandBuffer, slot: usize) {
        if !self.own_commands.contains(&cmd) {
            self.open.insert(slot);
        }
    }

    /// Closes `slot`; returns what waited for it alone.
    pub(crate) fn completed(&mut self, slot: usize) -> Vec<Retired> {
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

    /// How many handles wait.
    pub(crate) fn waiting(&self) -> usize {
        self.waiting.iter().map(|(_, handles)| handles.len()).sum()
    }

    /// `cmd` is one of the library's own one-shot command buffers until [`Self::end_own`].
    pub(crate) fn begin_own(&mut self, cmd: vk::CommandBuffer) {
        self.own_commands.push(cmd);
    }

    pub(crate) fn end_own(&mut self, cmd: vk::CommandBuffer) {
        self.own_commands.retain(|&own| own != cmd);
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
    fn handles_kept_for_frames_never_declared_complete_are_named_once() {
        let mut r = Retirement::default();
        r.recorded(vk::CommandBuffer::from_raw(1), 0);
        for n in 0..STALLED as u64 {
            assert!(r.stalled_warning().is_none(), "not yet at {n}");
            assert!(r.retire(vec![sampler(n)]).is_none());
        }
        let line = r.stalled_warning().expect("named");
        assert!(line.contains("4096") && line.contains("{0}") && !line.contains('\n'));
        assert!(r.stalled_warning().is_none(), "once");
    }

    #[test]
    fn the_librarys_own_commands_open_no_slot() {
        let mut r = Retirement::default();
        let own = vk::CommandBuffer::from_raw(7);
        r.begin_own(own);
        r.recorded(own, 0);
        assert!(r.retire(vec![sampler(1)]).is_some());
    }
}

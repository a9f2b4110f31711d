//! The context's part in deferred destruction (`vulkan/retire.rs`): what a drop retires, which
//! frame slots have commands in flight, and their completion, declared by the host.

use ash::vk;

use super::super::retire::Retired;
use super::Context;

impl Context {
    /// Destroys `handles` now, or once every frame slot with commands in flight has completed.
    pub(crate) fn retire(&self, handles: Vec<Retired>) {
        let (now, stalled) = match self.shared.retirement.lock() {
            Ok(mut retirement) => {
                let now = retirement.retire(handles);
                let stalled = cfg!(debug_assertions)
                    .then(|| retirement.stalled_warning())
                    .flatten();
                (now, stalled)
            }
            // Poisoned: leak rather than destroy what a frame may use.
            Err(_) => (None, None),
        };
        if let Some(line) = stalled {
            eprintln!("{line}");
        }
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
        self.shared.retirement.lock().map_or(0, |r| r.waiting())
    }

    /// Marks `cmd` as the library's own while `record` records into it.
    pub(crate) fn recording_own<T>(&self, cmd: vk::CommandBuffer, record: impl FnOnce() -> T) -> T {
        if let Ok(mut retirement) = self.shared.retirement.lock() {
            retirement.begin_own(cmd);
        }
        let value = record();
        if let Ok(mut retirement) = self.shared.retirement.lock() {
            retirement.end_own(cmd);
        }
        value
    }

    /// # Safety
    /// As [`super::super::retire::destroy`]: nothing pending or to be submitted names `handles`.
    unsafe fn destroy_now(&self, handles: Vec<Retired>) {
        if handles.is_empty() {
            return;
        }
        let shared = &self.shared;
        // SAFETY: forwarded from the caller; the handles were made on this context.
        unsafe {
            super::super::retire::destroy(
                &shared.device,
                shared.allocator(),
                &shared.ledger,
                handles,
            )
        };
    }
}

/// A renderer's part in the frame slots: its `prepare` of a slot declares the slot's previous
/// frame complete, and its `cmd_draw` opens the slot.
pub(crate) struct FrameSlots(Context);

impl FrameSlots {
    pub(crate) fn new(ctx: &Context) -> Self {
        Self(ctx.clone())
    }

    /// Declares `slot` complete. An index the renderer refuses later in `prepare` is
    /// declared too: the promise is about the host's slot, whichever renderer recorded it.
    ///
    /// # Safety
    /// As [`Context::frame_completed`].
    pub(crate) unsafe fn completed(&self, slot: usize) {
        // SAFETY: forwarded from the caller.
        unsafe { self.0.frame_completed(slot) };
    }

    pub(crate) fn recorded(&self, cmd: vk::CommandBuffer, slot: usize) {
        self.0.frame_recorded(cmd, slot);
    }
}

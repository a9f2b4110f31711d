//! One-shot command buffers: record, submit, wait. The library's own uploads, readbacks and
//! headless renders go through here; an embedding host records into its own buffers instead.

use ash::vk;

use super::Context;
use crate::error::{Error, Result, VkContext};

impl Context {
    /// Records `record` into a fresh primary command buffer, submits it and waits for it.
    pub fn submit_and_wait<T>(
        &self,
        record: impl FnOnce(vk::CommandBuffer) -> Result<T>,
    ) -> Result<T> {
        let device = self.device();
        let pool = self.lock_command_pool()?;
        let info = vk::CommandBufferAllocateInfo::default()
            .command_pool(*pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool belongs to this device and is locked for the duration.
        let cmd =
            unsafe { device.allocate_command_buffers(&info) }.vk("vkAllocateCommandBuffers")?[0];
        // SAFETY: the fence is created, waited and destroyed here.
        let fence = unsafe { device.create_fence(&vk::FenceCreateInfo::default(), None) }
            .vk("vkCreateFence");
        let mut maybe_pending = false;
        let result = fence.and_then(|fence| {
            let outcome = self.record_submit_wait(cmd, fence, record);
            maybe_pending = matches!(
                outcome,
                Err(Error::Vulkan {
                    operation: "vkWaitForFences",
                    ..
                } | Error::DeviceLost {
                    operation: "vkWaitForFences"
                })
            );
            if !maybe_pending {
                // SAFETY: the fence was waited for (or never submitted).
                unsafe { device.destroy_fence(fence, None) };
            }
            outcome
        });
        // A failed wait may leave the work pending: leak the fence and command buffer rather
        // than free what the GPU may still use.
        if !maybe_pending {
            // SAFETY: the command buffer is no longer pending (waited) or never submitted.
            unsafe { device.free_command_buffers(*pool, &[cmd]) };
        }
        result
    }

    fn record_submit_wait<T>(
        &self,
        cmd: vk::CommandBuffer,
        fence: vk::Fence,
        record: impl FnOnce(vk::CommandBuffer) -> Result<T>,
    ) -> Result<T> {
        let device = self.device();
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        // SAFETY: a freshly allocated command buffer in the initial state.
        unsafe { device.begin_command_buffer(cmd, &begin) }.vk("vkBeginCommandBuffer")?;
        // What it records completes before this returns: it opens no frame slot.
        let value = self.recording_own(cmd, || record(cmd));
        // SAFETY: the buffer is recording; it must be ended even when recording failed.
        let ended = unsafe { device.end_command_buffer(cmd) }.vk("vkEndCommandBuffer");
        let value = value?;
        ended?;
        let buffers = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
        let submit = [vk::SubmitInfo2::default().command_buffer_infos(&buffers)];
        {
            let queue = self.lock_queue()?;
            // SAFETY: the queue is externally synchronised by its lock.
            unsafe { device.queue_submit2(*queue, &submit, fence) }.vk("vkQueueSubmit2")?;
        }
        // SAFETY: the fence was just submitted with the work.
        unsafe { device.wait_for_fences(&[fence], true, u64::MAX) }.vk("vkWaitForFences")?;
        Ok(value)
    }
}

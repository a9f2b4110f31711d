//! Frames in flight: per slot a command buffer, the fence its submission signals, the
//! semaphore its swapchain image is acquired with, and two timestamps for its GPU time. A slot
//! is reused once its fence says its last frame completed, so the CPU records frame `n + 1`
//! while the GPU still runs frame `n`.

use dvr::ash::{self, vk};
use dvr::error::VkContext;
use dvr::vulkan::query::TimestampQueries;
use dvr::vulkan::Context;
use dvr::Result;

use super::gpu::Gpu;

pub struct FrameSlot {
    pub cmd: vk::CommandBuffer,
    pub fence: vk::Fence,
    pub acquired: vk::Semaphore,
    pub timestamps: TimestampQueries,
    /// Whether the slot's commands were submitted since it was made (its timestamps hold a
    /// frame).
    pub submitted: bool,
}

pub struct Frames {
    pub slots: Vec<FrameSlot>,
    device: ash::Device,
    pool: vk::CommandPool,
}

impl Frames {
    /// `count` slots, their fences signalled (nothing to wait for yet).
    pub fn new(gpu: &Gpu, ctx: &Context, count: u32) -> Result<Self> {
        let mut frames = Self {
            slots: Vec::new(),
            device: gpu.device.clone(),
            pool: gpu.command_pool,
        };
        // On an error, the drop destroys the slots made so far.
        for _ in 0..count {
            let timestamps = TimestampQueries::new(ctx, 2)?;
            // SAFETY: valid create infos on the Gpu's device and pool.
            unsafe {
                let cmd = gpu
                    .device
                    .allocate_command_buffers(
                        &vk::CommandBufferAllocateInfo::default()
                            .command_pool(gpu.command_pool)
                            .command_buffer_count(1),
                    )
                    .vk("vkAllocateCommandBuffers")?[0];
                let fence = gpu.device.create_fence(
                    &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                    None,
                );
                let fence = match fence {
                    Ok(fence) => fence,
                    Err(result) => {
                        gpu.device.free_command_buffers(gpu.command_pool, &[cmd]);
                        return Err(dvr::Error::from_vk("vkCreateFence", result));
                    }
                };
                let acquired = gpu
                    .device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None);
                let acquired = match acquired {
                    Ok(semaphore) => semaphore,
                    Err(result) => {
                        gpu.device.destroy_fence(fence, None);
                        gpu.device.free_command_buffers(gpu.command_pool, &[cmd]);
                        return Err(dvr::Error::from_vk("vkCreateSemaphore", result));
                    }
                };
                frames.slots.push(FrameSlot {
                    cmd,
                    fence,
                    acquired,
                    timestamps,
                    submitted: false,
                });
            }
        }
        Ok(frames)
    }

    /// Waits until slot `index`'s last frame has completed; returns its GPU milliseconds.
    pub fn wait(&self, index: usize) -> Result<Option<f64>> {
        let slot = &self.slots[index];
        // SAFETY: a fence of this device.
        unsafe { self.device.wait_for_fences(&[slot.fence], true, u64::MAX) }
            .vk("vkWaitForFences")?;
        if !slot.submitted {
            return Ok(None);
        }
        Ok(slot.timestamps.read_intervals_ms(2)?.first().copied())
    }
}

impl Drop for Frames {
    fn drop(&mut self) {
        // SAFETY: the caller waited for the device to be idle; each handle is destroyed once.
        unsafe {
            for slot in &self.slots {
                self.device.destroy_semaphore(slot.acquired, None);
                self.device.destroy_fence(slot.fence, None);
                self.device.free_command_buffers(self.pool, &[slot.cmd]);
            }
        }
    }
}

//! The physical device's properties, limits, memory and formats, as [`Context`] methods: here,
//! beside the context they read, so `physical_device.rs` (choosing a device) needs no context.

use ash::vk;

use super::Context;
use crate::vulkan::device::OptionalFeatures;

impl Context {
    pub fn properties(&self) -> &vk::PhysicalDeviceProperties {
        &self.shared.properties
    }

    pub fn limits(&self) -> &vk::PhysicalDeviceLimits {
        &self.shared.properties.limits
    }

    pub fn optional_features(&self) -> OptionalFeatures {
        self.shared.features
    }

    /// The device's name, e.g. `llvmpipe (LLVM 15.0.6, 256 bits)`.
    pub fn device_name(&self) -> String {
        self.shared
            .properties
            .device_name_as_c_str()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    }

    /// Bytes of device-local memory the process can still take: the largest device-local
    /// heap's remaining budget where `VK_EXT_memory_budget` reports it, else that heap's size.
    pub fn device_local_bytes(&self) -> u64 {
        let memory = &self.shared.memory_properties;
        let count = (memory.memory_heap_count as usize).min(vk::MAX_MEMORY_HEAPS);
        let mut budget = vk::PhysicalDeviceMemoryBudgetPropertiesEXT::default();
        if self.shared.features.memory_budget {
            let mut properties =
                vk::PhysicalDeviceMemoryProperties2::default().push_next(&mut budget);
            // SAFETY: valid physical device; the extension is enabled on the device.
            unsafe {
                self.shared.instance.get_physical_device_memory_properties2(
                    self.shared.physical_device,
                    &mut properties,
                )
            };
        }
        memory.memory_heaps[..count]
            .iter()
            .enumerate()
            .filter(|(_, h)| h.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL))
            .map(|(i, h)| {
                if self.shared.features.memory_budget {
                    budget.heap_budget[i].saturating_sub(budget.heap_usage[i])
                } else {
                    h.size
                }
            })
            .max()
            .unwrap_or(0)
    }

    /// The format's optimal-tiling features.
    pub fn format_features(&self, format: vk::Format) -> vk::FormatFeatureFlags {
        // SAFETY: valid physical device.
        unsafe {
            self.shared
                .instance
                .get_physical_device_format_properties(self.shared.physical_device, format)
        }
        .optimal_tiling_features
    }
}

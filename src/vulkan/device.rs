//! The logical device the library creates for its own context: one graphics+compute queue, the
//! Vulkan 1.3 features every renderer needs, and the optional features found on the physical
//! device ([`super::physical_device`]).
//!
//! The required features live here, side by side: `has_required_features` is what device
//! selection checks, `create_device` enables the same ones, and a host lending its device
//! ([`super::host`]) must have enabled them too.

use std::ffi::{c_char, CStr};

use ash::vk;

use crate::error::{Error, Result, VkContext};

/// Optional device features the library uses when present.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct OptionalFeatures {
    pub pipeline_statistics_query: bool,
    pub host_query_reset: bool,
    /// `VK_EXT_memory_budget`: how much memory the process may still use, per heap.
    pub memory_budget: bool,
}

/// The device features the renderers use: what a host must enable on the device it lends
/// (chain [`DeviceFeatures::vulkan13`] into its `VkDeviceCreateInfo`, enable
/// [`DeviceFeatures::extensions`]), and what it tells [`super::Context::from_host`] it enabled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeviceFeatures {
    /// Vulkan 1.3 `dynamicRendering` (required: renderers record rendering scopes, not passes).
    pub dynamic_rendering: bool,
    /// Vulkan 1.3 `synchronization2` (required: every barrier is a sync2 barrier).
    pub synchronization2: bool,
    /// Vulkan 1.3 `maintenance4` (required: the compute shaders' `LocalSizeId`).
    pub maintenance4: bool,
    /// The optional ones: fragment counts in benchmarks, host query resets, and
    /// `VK_EXT_memory_budget`'s remaining budget for volume checks.
    pub optional: OptionalFeatures,
}

impl DeviceFeatures {
    /// What every renderer needs, and nothing optional.
    pub const REQUIRED: Self = Self {
        dynamic_rendering: true,
        synchronization2: true,
        maintenance4: true,
        optional: OptionalFeatures {
            pipeline_statistics_query: false,
            host_query_reset: false,
            memory_budget: false,
        },
    };

    /// The Vulkan 1.3 features to chain into `VkDeviceCreateInfo` (through
    /// `VkPhysicalDeviceFeatures2`, or on their own).
    pub fn vulkan13(&self) -> vk::PhysicalDeviceVulkan13Features<'static> {
        vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(self.dynamic_rendering)
            .synchronization2(self.synchronization2)
            .maintenance4(self.maintenance4)
    }

    /// The device extensions to enable.
    pub fn extensions(&self) -> Vec<&'static CStr> {
        let mut names = Vec::new();
        if self.optional.memory_budget {
            names.push(ash::ext::memory_budget::NAME);
        }
        names
    }

    /// The features a device reports in its Vulkan 1.3 feature struct (optional ones off).
    pub fn of_vulkan13(features13: &vk::PhysicalDeviceVulkan13Features<'_>) -> Self {
        Self {
            dynamic_rendering: features13.dynamic_rendering != 0,
            synchronization2: features13.synchronization2 != 0,
            maintenance4: features13.maintenance4 != 0,
            optional: OptionalFeatures::default(),
        }
    }

    /// Refuses features that lack a required one, naming the first missing.
    pub fn check_required(&self) -> Result<()> {
        let required = [
            (self.dynamic_rendering, "dynamicRendering"),
            (self.synchronization2, "synchronization2"),
            (self.maintenance4, "maintenance4"),
        ];
        match required.iter().find(|(enabled, _)| !enabled) {
            Some((_, name)) => Err(Error::Missing {
                kind: "Vulkan 1.3 device feature",
                name: (*name).to_owned(),
            }),
            None => Ok(()),
        }
    }
}

/// What a host must enable on the device it lends: [`DeviceFeatures::REQUIRED`].
pub fn required_device_features() -> DeviceFeatures {
    DeviceFeatures::REQUIRED
}

/// Whether the Vulkan 1.3 features the library needs are all there: `dynamicRendering`,
/// `synchronization2` and `maintenance4`.
pub(crate) fn has_required_features(features13: &vk::PhysicalDeviceVulkan13Features<'_>) -> bool {
    DeviceFeatures::of_vulkan13(features13)
        .check_required()
        .is_ok()
}

/// Creates a device on `physical_device` with one queue of `queue_family_index`, the required
/// features, and the `optional` ones (which `physical_device` must support).
pub(crate) fn create_device(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
    queue_family_index: u32,
    optional: OptionalFeatures,
) -> Result<ash::Device> {
    let enabled_extensions: Vec<*const c_char> = if optional.memory_budget {
        vec![ash::ext::memory_budget::NAME.as_ptr()]
    } else {
        Vec::new()
    };
    let priorities = [1.0f32];
    let queue_info = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(queue_family_index)
        .queue_priorities(&priorities)];
    let mut features13 = vk::PhysicalDeviceVulkan13Features::default()
        .dynamic_rendering(true)
        .synchronization2(true)
        .maintenance4(true);
    let mut features12 =
        vk::PhysicalDeviceVulkan12Features::default().host_query_reset(optional.host_query_reset);
    let base = vk::PhysicalDeviceFeatures::default()
        .pipeline_statistics_query(optional.pipeline_statistics_query);
    let mut features = vk::PhysicalDeviceFeatures2::default()
        .features(base)
        .push_next(&mut features12)
        .push_next(&mut features13);
    let info = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queue_info)
        .enabled_extension_names(&enabled_extensions)
        .push_next(&mut features);
    // SAFETY: valid physical device; the create info lives until the call returns.
    unsafe { instance.create_device(physical_device, &info, None) }.vk("vkCreateDevice")
}

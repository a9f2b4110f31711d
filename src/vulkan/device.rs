//! The logical device the library creates for its own context: one graphics+compute queue, the
//! Vulkan 1.3 features every renderer needs, and the optional features found on the physical
//! device ([`super::physical_device`]).
//!
//! The required features live here, side by side: `has_required_features` is what device
//! selection checks, `create_device` enables the same ones, and a host lending its device
//! ([`super::host`]) must have enabled them too.

use std::ffi::c_char;

use ash::vk;

use super::physical_device::OptionalFeatures;
use crate::error::{Result, VkContext};

/// Whether the Vulkan 1.3 features the library needs are all there: `dynamicRendering`,
/// `synchronization2` and `maintenance4`.
pub(crate) fn has_required_features(features13: &vk::PhysicalDeviceVulkan13Features<'_>) -> bool {
    features13.dynamic_rendering != 0
        && features13.synchronization2 != 0
        && features13.maintenance4 != 0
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

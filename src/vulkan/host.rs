//! The borrowed-handle path: a host engine lends its instance, device and queue (and, if it has
//! one to share, its allocator) as [`HostHandles`] to [`super::Context::from_host`], and the renderers
//! then record into the host's command buffers.
//!
//! Handle ownership lives here too. Borrowed handles are never destroyed: the library destroys
//! only what it made itself (its command pool and, when the host lent none, its allocator), and
//! when a borrowed context goes away it waits only on the lent queue, not on the whole device.
//! A context the library created ([`super::Context::new`]) owns everything and destroys it all.

use std::sync::{Arc, Mutex};

use ash::vk;
use gpu_allocator::vulkan::Allocator;

use super::device::DeviceFeatures;
use super::instance::{destroy_instance, Messenger};

/// A host's Vulkan handles, lent to the library (see [`super::Context::from_host`]).
pub struct HostHandles {
    /// The loader entry the host's instance was created with.
    pub entry: ash::Entry,
    /// The host's instance (Vulkan 1.3).
    pub instance: ash::Instance,
    /// The physical device `device` was created on.
    pub physical_device: vk::PhysicalDevice,
    /// The host's device, created with at least [`DeviceFeatures::REQUIRED`]
    /// (see [`super::required_device_features`]).
    pub device: ash::Device,
    /// What the host enabled on `device`: checked against what the renderers need, and the
    /// optional features it has are used.
    pub enabled_features: DeviceFeatures,
    /// A queue family with graphics and compute.
    pub queue_family_index: u32,
    /// A queue of that family, the one the host submits the renderers' frames to. The library
    /// submits to it itself (and waits) only from its one-shot helpers: uploads, headless
    /// updates, read-backs, and a renderer's drop waits for it; during those the host must not
    /// submit to it from another thread.
    pub queue: vk::Queue,
    /// The host's allocator, if it has one to share; otherwise the library makes its own.
    pub allocator: Option<Arc<Mutex<Allocator>>>,
    /// Whether the host enabled `VK_EXT_debug_utils` on the instance (for object names).
    pub debug_utils_enabled: bool,
    /// The host's pipeline cache, used for every pipeline the renderers make; null for none.
    pub pipeline_cache: vk::PipelineCache,
}

/// Before tearing a context down: waits for the whole device when the library owns it, and only
/// for the context's queue when it is borrowed (a host's other queues are its own business, and
/// not ours to synchronise). Errors are ignored: this runs while dropping.
///
/// # Safety
/// `device` and `queue` are the context's, and valid; `queue` is not in use on another thread.
pub(crate) unsafe fn wait_before_teardown(
    owns_handles: bool,
    device: &ash::Device,
    queue: Option<vk::Queue>,
) {
    // SAFETY: upheld by the caller.
    unsafe {
        if owns_handles {
            let _ = device.device_wait_idle();
        } else if let Some(queue) = queue {
            let _ = device.queue_wait_idle(queue);
        }
    }
}

/// Destroys the device, then the messenger and the instance, when the library created them
/// (`owns_handles`); borrowed handles are never destroyed.
///
/// # Safety
/// With `owns_handles`, the handles are the library's own, everything made from the device is
/// already destroyed, and none of them is used afterwards.
pub(crate) unsafe fn destroy_if_owned(
    owns_handles: bool,
    instance: &ash::Instance,
    device: &ash::Device,
    messenger: Option<&Messenger>,
) {
    if owns_handles {
        // SAFETY: upheld by the caller.
        unsafe {
            device.destroy_device(None);
            destroy_instance(instance, messenger);
        }
    }
}

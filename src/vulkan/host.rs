//! The borrowed-handle path: a host engine lends its instance, device and queue (and, if it has
//! one to share, its allocator) as [`HostHandles`] to [`Context::from_host`], and the renderers
//! then record into the host's command buffers.
//!
//! Handle ownership lives here too. Borrowed handles are never destroyed: the library destroys
//! only what it made itself (its command pool and, when the host lent none, its allocator), and
//! when a borrowed context goes away it waits only on the lent queue, not on the whole device.
//! A context the library created ([`Context::new`]) owns everything and destroys it all.

use std::sync::{Arc, Mutex};

use ash::vk;
use gpu_allocator::vulkan::Allocator;

use super::context::Assembly;
use super::device::DeviceFeatures;
use super::instance::{destroy_instance, Messenger};
use super::Context;
use crate::error::{Error, Result};

/// A host's Vulkan handles, lent to the library (see [`Context::from_host`]).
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

impl Context {
    /// Wraps a host's handles. Nothing in `host` is destroyed by the library; the library makes
    /// (and destroys) only its command pool and, when `host.allocator` is `None`, its allocator.
    ///
    /// Refuses, with a typed error and before making anything, a physical device below
    /// Vulkan 1.3 ([`Error::NoSuitableDevice`]) and enabled features that lack one the
    /// renderers need ([`Error::Missing`]).
    ///
    /// # Safety
    /// The handles must be valid, belong together, and outlive every clone of the returned
    /// context and every resource made with it; `enabled_features` must be what the device
    /// was created with.
    pub unsafe fn from_host(host: HostHandles) -> Result<Self> {
        // SAFETY: the physical device is valid (upheld by the caller).
        let properties = unsafe {
            host.instance
                .get_physical_device_properties(host.physical_device)
        };
        if properties.api_version < vk::API_VERSION_1_3 {
            return Err(Error::NoSuitableDevice(format!(
                "the host's device supports Vulkan {}.{}; the renderers need 1.3",
                vk::api_version_major(properties.api_version),
                vk::api_version_minor(properties.api_version)
            )));
        }
        host.enabled_features.check_required()?;
        // SAFETY: as above.
        let families = unsafe {
            host.instance
                .get_physical_device_queue_family_properties(host.physical_device)
        };
        let needed = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
        let family = families.get(host.queue_family_index as usize);
        if !family.is_some_and(|f| f.queue_flags.contains(needed)) {
            return Err(Error::NoSuitableDevice(format!(
                "queue family {} of the host's device lacks graphics and compute",
                host.queue_family_index
            )));
        }
        Self::assemble(Assembly {
            entry: host.entry,
            instance: host.instance,
            physical_device: host.physical_device,
            device: host.device,
            queue_family_index: host.queue_family_index,
            queue: Some(host.queue),
            allocator: host.allocator,
            debug_utils_enabled: host.debug_utils_enabled,
            features: host.enabled_features.optional,
            pipeline_cache: host.pipeline_cache,
            messenger: None,
            validation: Box::default(),
            validation_enabled: false,
            owns_handles: false,
        })
    }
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

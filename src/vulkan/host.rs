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
    /// updates, read-backs; during those the host must not submit to it from another thread.
    pub queue: vk::Queue,
    /// The host's allocator, if it has one to share; otherwise the library makes its own.
    pub allocator: Option<Arc<Mutex<Allocator>>>,
    /// Whether the host enabled `VK_EXT_debug_utils` on the instance (for object names).
    pub debug_utils_enabled: bool,
    /// The host's pipeline cache, used for every pipeline the renderers make; null for none.
    pub pipeline_cache: vk::PipelineCache,
}

/// A host's handles as raw values, for a host built on another version of `ash` (or on no
/// Rust binding at all): every handle as its `u64` (what `vk::Handle::as_raw` gives in any
/// ash), and the loader's `vkGetInstanceProcAddr` as a plain function pointer, from which the
/// library loads its own instance and device function tables. A host sharing no allocator
/// type with the library lends none: the library makes its own on the device.
#[derive(Clone, Copy, Debug)]
pub struct RawHostHandles {
    /// The loader's (or the host's) `vkGetInstanceProcAddr`.
    pub get_instance_proc_addr: vk::PFN_vkGetInstanceProcAddr,
    /// `VkInstance` (Vulkan 1.3).
    pub instance: u64,
    /// `VkPhysicalDevice`.
    pub physical_device: u64,
    /// `VkDevice`, created with at least [`DeviceFeatures::REQUIRED`].
    pub device: u64,
    pub enabled_features: DeviceFeatures,
    pub queue_family_index: u32,
    /// `VkQueue`, as [`HostHandles::queue`].
    pub queue: u64,
    pub debug_utils_enabled: bool,
    /// `VkPipelineCache`; 0 for none.
    pub pipeline_cache: u64,
}

impl HostHandles {
    /// The handles of `raw`, with the library's own `ash` tables loaded for them through
    /// `raw.get_instance_proc_addr`; no allocator (the library makes its own).
    ///
    /// # Safety
    /// Every handle is valid and of the kind its field says, `device` was created on
    /// `physical_device` of `instance` with `enabled_features`, `queue` is of
    /// `queue_family_index` on `device`, and `get_instance_proc_addr` is the loader's (or one
    /// that resolves `instance`'s and `device`'s functions); all of them outlive the context,
    /// as [`super::Context::from_host`] requires of lent handles.
    pub unsafe fn from_raw(raw: RawHostHandles) -> Self {
        use ash::vk::Handle;
        let static_fn = ash::StaticFn {
            get_instance_proc_addr: raw.get_instance_proc_addr,
        };
        let instance_handle = vk::Instance::from_raw(raw.instance);
        // SAFETY: upheld by the caller: the function resolves this valid instance's and
        // device's entry points.
        let (entry, instance, device) = unsafe {
            let entry = ash::Entry::from_static_fn(static_fn.clone());
            let instance = ash::Instance::load(&static_fn, instance_handle);
            let device = ash::Device::load(instance.fp_v1_0(), vk::Device::from_raw(raw.device));
            (entry, instance, device)
        };
        Self {
            entry,
            instance,
            physical_device: vk::PhysicalDevice::from_raw(raw.physical_device),
            device,
            enabled_features: raw.enabled_features,
            queue_family_index: raw.queue_family_index,
            queue: vk::Queue::from_raw(raw.queue),
            allocator: None,
            debug_utils_enabled: raw.debug_utils_enabled,
            pipeline_cache: vk::PipelineCache::from_raw(raw.pipeline_cache),
        }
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

//! [`Context::from_host`]: a context around a host's handles ([`HostHandles`]), beside the
//! context it assembles, so `host.rs` (the handles and who destroys them) needs no context.

use ash::vk;

use super::{Assembly, Context};
use crate::error::{Error, Result};
use crate::vulkan::host::HostHandles;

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

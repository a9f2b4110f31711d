//! The physical device: choosing one for the library's own context (ranked by type, filtered by
//! `DVR_DEVICE` / [`super::ContextDesc::device_filter`]), and the queries made of it: properties
//! and limits, memory heaps and budget, the optional features the library uses when present.
//!
//! The queries are [`super::Context`] methods, in `context/queries.rs`
//! ([`super::Context::limits`], [`super::Context::format_features`], ...). The features a device must have are in
//! [`super::device`], which enables them; choosing here rejects devices without them.

use std::ffi::CStr;

use ash::vk;

use super::device::has_required_features;
pub use super::device::OptionalFeatures;
use crate::error::{Error, Result, VkContext};

/// What a host needs of a device beyond what the renderers need: device extensions, and a
/// test of each graphics+compute queue family (a window's host: that it presents to its
/// surface).
pub struct HostNeeds<'a> {
    pub extensions: &'a [&'a CStr],
    /// Whether queue family `index` of the device serves the host; `None` when any does.
    pub family: Option<&'a dyn Fn(vk::PhysicalDevice, u32) -> bool>,
    /// What a device lacks when no family passes, for the error (e.g. "no queue presents to
    /// the window").
    pub family_lack: &'a str,
}

impl HostNeeds<'_> {
    /// Nothing beyond the renderers' needs (the library's own context).
    pub const NONE: HostNeeds<'static> = HostNeeds {
        extensions: &[],
        family: None,
        family_lack: "",
    };
}

/// A physical device with Vulkan 1.3, the features the renderers need and a graphics+compute
/// queue family, ranked discrete > integrated > virtual > CPU; with `filter`, only devices whose
/// name contains it (case-insensitively). Returns the device and the queue family's index.
pub(crate) fn pick_physical_device(
    instance: &ash::Instance,
    filter: Option<&str>,
) -> Result<(vk::PhysicalDevice, u32)> {
    pick_physical_device_for(instance, filter, &HostNeeds::NONE)
}

/// The device the library's own context would choose (Vulkan 1.3, the renderers' features,
/// a graphics+compute queue family, ranked discrete > integrated > virtual > CPU, `filter`
/// matching its name) among those that also meet a host's `needs` (`dvr view`: the swapchain
/// extension and a queue that presents to its window). Returns the device and the family;
/// the error names what each device lacks.
pub fn pick_physical_device_for(
    instance: &ash::Instance,
    filter: Option<&str>,
    needs: &HostNeeds<'_>,
) -> Result<(vk::PhysicalDevice, u32)> {
    // SAFETY: valid instance.
    let devices =
        unsafe { instance.enumerate_physical_devices() }.vk("vkEnumeratePhysicalDevices")?;
    let mut rejected = Vec::new();
    let mut candidates = Vec::new();
    for physical_device in devices {
        // SAFETY: valid physical device handles from the enumeration above.
        let properties = unsafe { instance.get_physical_device_properties(physical_device) };
        let name = properties
            .device_name_as_c_str()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if let Some(filter) = filter {
            if !name.to_lowercase().contains(&filter.to_lowercase()) {
                rejected.push(format!("{name}: does not match DVR_DEVICE={filter:?}"));
                continue;
            }
        }
        if properties.api_version < vk::API_VERSION_1_3 {
            rejected.push(format!("{name}: Vulkan 1.3 needed"));
            continue;
        }
        let mut features13 = vk::PhysicalDeviceVulkan13Features::default();
        let mut features = vk::PhysicalDeviceFeatures2::default().push_next(&mut features13);
        unsafe { instance.get_physical_device_features2(physical_device, &mut features) };
        if !has_required_features(&features13) {
            rejected.push(format!(
                "{name}: needs dynamicRendering, synchronization2 and maintenance4"
            ));
            continue;
        }
        // SAFETY: as above.
        let extensions = unsafe { instance.enumerate_device_extension_properties(physical_device) }
            .unwrap_or_default();
        if let Some(missing) = needs.extensions.iter().find(|&&wanted| {
            !extensions
                .iter()
                .any(|e| e.extension_name_as_c_str() == Ok(wanted))
        }) {
            rejected.push(format!("{name}: no {}", missing.to_string_lossy()));
            continue;
        }
        let families =
            unsafe { instance.get_physical_device_queue_family_properties(physical_device) };
        let wanted = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
        let capable = |index: usize| families[index].queue_flags.contains(wanted);
        if !(0..families.len()).any(capable) {
            rejected.push(format!("{name}: no graphics+compute queue family"));
            continue;
        }
        let serves = |index: usize| {
            capable(index)
                && needs
                    .family
                    .map_or(true, |f| f(physical_device, index as u32))
        };
        let Some(family) = (0..families.len()).find(|&i| serves(i)) else {
            rejected.push(format!("{name}: {}", needs.family_lack));
            continue;
        };
        let rank = match properties.device_type {
            vk::PhysicalDeviceType::DISCRETE_GPU => 0,
            vk::PhysicalDeviceType::INTEGRATED_GPU => 1,
            vk::PhysicalDeviceType::VIRTUAL_GPU => 2,
            vk::PhysicalDeviceType::CPU => 3,
            _ => 4,
        };
        candidates.push((rank, physical_device, family as u32));
    }
    candidates.sort_by_key(|c| c.0);
    candidates
        .first()
        .map(|&(_, device, family)| (device, family))
        .ok_or_else(|| {
            let detail = if rejected.is_empty() {
                "no Vulkan devices found (is mesa-vulkan-drivers installed?)".to_string()
            } else {
                rejected.join("; ")
            };
            Error::NoSuitableDevice(detail)
        })
}

/// Which of the [`OptionalFeatures`] `physical_device` supports (and so the library's own
/// device enables).
pub(crate) fn supported_optional_features(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
) -> Result<OptionalFeatures> {
    let mut supported12 = vk::PhysicalDeviceVulkan12Features::default();
    let mut supported = vk::PhysicalDeviceFeatures2::default().push_next(&mut supported12);
    // SAFETY: valid physical device.
    unsafe { instance.get_physical_device_features2(physical_device, &mut supported) };
    // SAFETY: valid physical device.
    let extensions = unsafe { instance.enumerate_device_extension_properties(physical_device) }
        .vk("vkEnumerateDeviceExtensionProperties")?;
    let has_extension = |name: &std::ffi::CStr| {
        extensions
            .iter()
            .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == name))
    };
    Ok(OptionalFeatures {
        pipeline_statistics_query: supported.features.pipeline_statistics_query != 0,
        host_query_reset: supported12.host_query_reset != 0,
        memory_budget: has_extension(ash::ext::memory_budget::NAME),
    })
}

/// The device's properties (limits included) and memory properties.
///
/// # Safety
/// `physical_device` is a valid handle enumerated from `instance`.
pub(crate) unsafe fn properties(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
) -> (
    vk::PhysicalDeviceProperties,
    vk::PhysicalDeviceMemoryProperties,
) {
    // SAFETY: upheld by the caller.
    unsafe {
        (
            instance.get_physical_device_properties(physical_device),
            instance.get_physical_device_memory_properties(physical_device),
        )
    }
}

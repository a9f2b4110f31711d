//! The Vulkan instance the library creates for its own context: the loader version check, the
//! validation-layer policy ([`Validation`]), `VK_EXT_debug_utils`, and hooking the messenger of
//! [`super::debug`] up to the instance (chained into `vkCreateInstance` as well, so the layer's
//! messages about instance creation are counted too).
//!
//! Only [`super::Context::new`] comes here; a borrowed context ([`super::host`]) uses the host's
//! instance as it is.

use std::ffi::{c_char, CStr};

use ash::vk;

use super::debug::{messenger_info, ValidationCounter};
use crate::error::{Error, Result, VkContext};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Whether to enable `VK_LAYER_KHRONOS_validation`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Validation {
    /// Never.
    Off,
    /// When the layer is installed (the default in debug builds).
    IfAvailable,
    /// Always; creating the context fails without the layer (what tests use).
    Required,
}

impl Validation {
    /// Whether to enable the layer, given whether it is installed: `Required` without it is
    /// an error (hosts such as `dvr view` follow the same policy).
    pub fn enabled(self, layer_installed: bool) -> Result<bool> {
        match self {
            Validation::Off => Ok(false),
            Validation::IfAvailable => Ok(layer_installed),
            Validation::Required if layer_installed => Ok(true),
            Validation::Required => Err(Error::Missing {
                kind: "layer",
                name: VALIDATION_LAYER.to_string_lossy().into_owned(),
            }),
        }
    }
}

/// The debug-utils messenger the library made on its own instance, with its loader.
pub(crate) type Messenger = (ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT);

/// What [`create_instance`] made: the instance, its messenger (with validation and debug utils
/// on), and whether the validation layer is enabled.
pub(crate) type InstanceParts = (ash::Instance, Option<Messenger>, bool);

/// Whether the loader offers `VK_EXT_debug_utils`.
pub(crate) fn has_debug_utils(entry: &ash::Entry) -> bool {
    // SAFETY: enumerating instance extensions has no preconditions.
    unsafe { entry.enumerate_instance_extension_properties(None) }
        .map(|exts| {
            exts.iter().any(|e| {
                e.extension_name_as_c_str()
                    .is_ok_and(|n| n == ash::ext::debug_utils::NAME)
            })
        })
        .unwrap_or(false)
}

/// Creates a Vulkan 1.3 instance with the validation layer as `validation` asks (and the layer's
/// synchronization validation when `synchronization_validation`), `VK_EXT_debug_utils`
/// when the loader has it, and a messenger feeding `counter` when both are on. On failure
/// nothing is left behind.
pub(crate) fn create_instance(
    entry: &ash::Entry,
    validation: Validation,
    synchronization_validation: bool,
    counter: &ValidationCounter,
) -> Result<InstanceParts> {
    // SAFETY: enumerating layers and the instance version has no preconditions.
    let version = unsafe { entry.try_enumerate_instance_version() }
        .vk("vkEnumerateInstanceVersion")?
        .unwrap_or(vk::API_VERSION_1_0);
    if version < vk::API_VERSION_1_3 {
        return Err(Error::NoSuitableDevice(format!(
            "the Vulkan loader offers {}.{}, 1.3 is needed",
            vk::api_version_major(version),
            vk::api_version_minor(version)
        )));
    }
    let layers = unsafe { entry.enumerate_instance_layer_properties() }
        .vk("vkEnumerateInstanceLayerProperties")?;
    let has_layer = layers
        .iter()
        .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == VALIDATION_LAYER));
    let validation = validation.enabled(has_layer)?;
    let debug_utils = has_debug_utils(entry);
    let layer_names: Vec<*const c_char> = if validation {
        vec![VALIDATION_LAYER.as_ptr()]
    } else {
        Vec::new()
    };
    let mut extension_names: Vec<*const c_char> = Vec::new();
    if debug_utils {
        extension_names.push(ash::ext::debug_utils::NAME.as_ptr());
    }
    let app_info = vk::ApplicationInfo::default()
        .application_name(c"dvr")
        .engine_name(c"dvr")
        .api_version(vk::API_VERSION_1_3);
    let enabled_features = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
    let mut validation_features =
        vk::ValidationFeaturesEXT::default().enabled_validation_features(&enabled_features);
    let mut messenger_create = messenger_info(counter);
    let mut info = vk::InstanceCreateInfo::default()
        .application_info(&app_info)
        .enabled_layer_names(&layer_names)
        .enabled_extension_names(&extension_names);
    if validation && debug_utils {
        // Chained so messages from vkCreateInstance itself are counted as well.
        info = info.push_next(&mut messenger_create);
    }
    if validation && synchronization_validation {
        info = info.push_next(&mut validation_features);
    }
    // SAFETY: the create info and everything it points to live until the call returns.
    let instance = unsafe { entry.create_instance(&info, None) }.vk("vkCreateInstance")?;
    let messenger = if validation && debug_utils {
        let loader = ash::ext::debug_utils::Instance::new(entry, &instance);
        // SAFETY: valid instance; the counter outlives the messenger (both owned by Shared).
        match unsafe { loader.create_debug_utils_messenger(&messenger_info(counter), None) } {
            Ok(handle) => Some((loader, handle)),
            Err(result) => {
                // SAFETY: nothing else was created from the instance.
                unsafe { instance.destroy_instance(None) };
                return Err(Error::Vulkan {
                    operation: "vkCreateDebugUtilsMessengerEXT",
                    result,
                });
            }
        }
    } else {
        None
    };
    Ok((instance, messenger, validation))
}

/// Destroys the messenger (if any), then the instance.
///
/// # Safety
/// Both were created by [`create_instance`]; everything else created from the instance (the
/// device included) is already destroyed, and neither is used afterwards.
pub(crate) unsafe fn destroy_instance(instance: &ash::Instance, messenger: Option<&Messenger>) {
    // SAFETY: guaranteed by the caller.
    unsafe {
        if let Some((loader, handle)) = messenger {
            loader.destroy_debug_utils_messenger(*handle, None);
        }
        instance.destroy_instance(None);
    }
}

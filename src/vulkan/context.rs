//! The Vulkan context: instance, physical device, device, one graphics+compute queue, the
//! allocator and a command pool for the library's own one-shot submissions.
//!
//! Either the library creates everything ([`Context::new`]) or a host lends its handles
//! ([`Context::from_host`]); only what the library created is destroyed when the last clone of
//! the context goes away.

use std::ffi::{c_char, CStr, CString};
use std::mem::ManuallyDrop;
use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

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

/// How the library creates its own context.
#[derive(Clone, Debug)]
pub struct ContextDesc {
    /// Validation layer policy. Default: `IfAvailable` in debug builds, `Off` in release; the
    /// environment variable `DVR_VALIDATION` (`0`, `1`, `required`) overrides it.
    pub validation: Validation,
    /// Also enable the layer's synchronization validation (only with validation on).
    pub synchronization_validation: bool,
    /// A case-insensitive substring of the device name to pick; default: `DVR_DEVICE`.
    pub device_filter: Option<String>,
}

impl Default for ContextDesc {
    fn default() -> Self {
        let validation = match std::env::var("DVR_VALIDATION").as_deref() {
            Ok("0") | Ok("off") => Validation::Off,
            Ok("required") => Validation::Required,
            Ok(_) => Validation::IfAvailable,
            Err(_) if cfg!(debug_assertions) => Validation::IfAvailable,
            Err(_) => Validation::Off,
        };
        Self {
            validation,
            synchronization_validation: true,
            device_filter: std::env::var("DVR_DEVICE").ok().filter(|s| !s.is_empty()),
        }
    }
}

impl ContextDesc {
    /// Validation required, with synchronization validation: what tests use.
    pub fn for_tests() -> Self {
        Self {
            validation: Validation::Required,
            ..Self::default()
        }
    }
}

/// A host's Vulkan handles, lent to the library (see [`Context::from_host`]).
pub struct HostHandles {
    /// The loader entry the host's instance was created with.
    pub entry: ash::Entry,
    /// The host's instance (Vulkan 1.3).
    pub instance: ash::Instance,
    /// The physical device `device` was created on.
    pub physical_device: vk::PhysicalDevice,
    /// The host's device, created with `dynamicRendering`, `synchronization2` and `maintenance4`.
    pub device: ash::Device,
    /// A queue family with graphics and compute.
    pub queue_family_index: u32,
    /// A queue of that family. The library submits to it only from its one-shot helpers, and
    /// the host must not submit to it from another thread at the same time.
    pub queue: vk::Queue,
    /// The host's allocator, if it has one to share; otherwise the library makes its own.
    pub allocator: Option<Arc<Mutex<Allocator>>>,
    /// Whether the host enabled `VK_EXT_debug_utils` on the instance (for object names).
    pub debug_utils_enabled: bool,
}

/// Optional device features the library uses when present.
#[derive(Clone, Copy, Debug, Default)]
pub struct OptionalFeatures {
    pub pipeline_statistics_query: bool,
    pub host_query_reset: bool,
    /// `VK_EXT_memory_budget`: how much memory the process may still use, per heap.
    pub memory_budget: bool,
}

pub(crate) struct Shared {
    pub(crate) entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    pub(crate) physical_device: vk::PhysicalDevice,
    pub(crate) device: ash::Device,
    pub(crate) queue_family_index: u32,
    queue: Mutex<vk::Queue>,
    allocator: ManuallyDrop<Arc<Mutex<Allocator>>>,
    command_pool: Mutex<vk::CommandPool>,
    pub(crate) properties: vk::PhysicalDeviceProperties,
    pub(crate) memory_properties: vk::PhysicalDeviceMemoryProperties,
    pub(crate) features: OptionalFeatures,
    debug_utils: Option<ash::ext::debug_utils::Device>,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    // Boxed so the messenger's user-data pointer stays valid however `Shared` moves.
    validation: Box<ValidationCounter>,
    validation_enabled: bool,
    owns_handles: bool,
}

/// A Vulkan device and queue, owned or borrowed; cheap to clone.
#[derive(Clone)]
pub struct Context {
    pub(crate) shared: Arc<Shared>,
}

impl std::fmt::Debug for Context {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Context")
            .field("device", &self.device_name())
            .field("owns_handles", &self.shared.owns_handles)
            .finish()
    }
}

impl Context {
    /// Creates an instance, picks a physical device (a discrete GPU first, a CPU implementation
    /// such as lavapipe last, `desc.device_filter` to choose) and creates a device with one
    /// graphics+compute queue.
    pub fn new(desc: &ContextDesc) -> Result<Self> {
        // SAFETY: loading the system's Vulkan loader runs its initialisation code, which is the
        // documented way to use it.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        let validation = Box::<ValidationCounter>::default();
        let (instance, messenger_handles, validation_enabled) =
            create_instance(&entry, desc, &validation)?;
        // From here on, a failure must destroy the instance (and the messenger) we made.
        let cleanup_instance = |instance: &ash::Instance, messenger: &Option<_>| {
            // SAFETY: nothing else was created from this instance yet.
            unsafe {
                if let Some((loader, handle)) = messenger {
                    let loader: &ash::ext::debug_utils::Instance = loader;
                    loader.destroy_debug_utils_messenger(*handle, None);
                }
                instance.destroy_instance(None);
            }
        };
        let picked = pick_physical_device(&instance, desc.device_filter.as_deref());
        let (physical_device, queue_family_index) = match picked {
            Ok(picked) => picked,
            Err(e) => {
                cleanup_instance(&instance, &messenger_handles);
                return Err(e);
            }
        };
        let created = create_device(&instance, physical_device, queue_family_index);
        let (device, features) = match created {
            Ok(created) => created,
            Err(e) => {
                cleanup_instance(&instance, &messenger_handles);
                return Err(e);
            }
        };
        let debug_utils_enabled = messenger_handles.is_some() || has_debug_utils(&entry);
        Self::assemble(Assembly {
            entry,
            instance,
            physical_device,
            device,
            queue_family_index,
            queue: None,
            allocator: None,
            debug_utils_enabled,
            features,
            messenger: messenger_handles,
            validation,
            validation_enabled,
            owns_handles: true,
        })
    }

    /// Wraps a host's handles. Nothing in `host` is destroyed by the library; the library makes
    /// (and destroys) only its command pool and, when `host.allocator` is `None`, its allocator.
    ///
    /// # Safety
    /// The handles must be valid, belong together, and outlive every clone of the returned
    /// context and every resource made with it. The device must have been created with Vulkan
    /// 1.3's `dynamicRendering`, `synchronization2` and `maintenance4` enabled.
    pub unsafe fn from_host(host: HostHandles) -> Result<Self> {
        Self::assemble(Assembly {
            entry: host.entry,
            instance: host.instance,
            physical_device: host.physical_device,
            device: host.device,
            queue_family_index: host.queue_family_index,
            queue: Some(host.queue),
            allocator: host.allocator,
            debug_utils_enabled: host.debug_utils_enabled,
            features: OptionalFeatures::default(),
            messenger: None,
            validation: Box::default(),
            validation_enabled: false,
            owns_handles: false,
        })
    }

    fn assemble(parts: Assembly) -> Result<Self> {
        let Assembly {
            entry,
            instance,
            physical_device,
            device,
            queue_family_index,
            queue,
            allocator,
            debug_utils_enabled,
            features,
            messenger,
            validation,
            validation_enabled,
            owns_handles,
        } = parts;
        // SAFETY: the handles are valid (created above, or guaranteed by `from_host`'s caller).
        let (properties, memory_properties, queue) = unsafe {
            (
                instance.get_physical_device_properties(physical_device),
                instance.get_physical_device_memory_properties(physical_device),
                queue.unwrap_or_else(|| device.get_device_queue(queue_family_index, 0)),
            )
        };
        let destroy_owned = || {
            if owns_handles {
                // SAFETY: on this error path nothing else was made from these handles.
                unsafe {
                    device.destroy_device(None);
                    if let Some((loader, handle)) = &messenger {
                        loader.destroy_debug_utils_messenger(*handle, None);
                    }
                    instance.destroy_instance(None);
                }
            }
        };
        let allocator = match allocator {
            Some(allocator) => allocator,
            None => {
                let created = Allocator::new(&AllocatorCreateDesc {
                    instance: instance.clone(),
                    device: device.clone(),
                    physical_device,
                    debug_settings: Default::default(),
                    buffer_device_address: false,
                    allocation_sizes: Default::default(),
                });
                match created {
                    Ok(a) => Arc::new(Mutex::new(a)),
                    Err(source) => {
                        destroy_owned();
                        return Err(Error::Allocation {
                            what: "allocator",
                            source,
                        });
                    }
                }
            }
        };
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family_index)
            .flags(
                vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER
                    | vk::CommandPoolCreateFlags::TRANSIENT,
            );
        // SAFETY: valid device and create info.
        let command_pool = match unsafe { device.create_command_pool(&pool_info, None) } {
            Ok(pool) => pool,
            Err(result) => {
                drop(allocator);
                destroy_owned();
                return Err(Error::Vulkan {
                    operation: "vkCreateCommandPool",
                    result,
                });
            }
        };
        let debug_utils =
            debug_utils_enabled.then(|| ash::ext::debug_utils::Device::new(&instance, &device));
        let shared = Shared {
            entry,
            instance,
            physical_device,
            device,
            queue_family_index,
            queue: Mutex::new(queue),
            allocator: ManuallyDrop::new(allocator),
            command_pool: Mutex::new(command_pool),
            properties,
            memory_properties,
            features,
            debug_utils,
            messenger,
            validation,
            validation_enabled,
            owns_handles,
        };
        Ok(Self {
            shared: Arc::new(shared),
        })
    }

    pub fn device(&self) -> &ash::Device {
        &self.shared.device
    }

    pub fn instance(&self) -> &ash::Instance {
        &self.shared.instance
    }

    pub fn entry(&self) -> &ash::Entry {
        &self.shared.entry
    }

    pub fn physical_device(&self) -> vk::PhysicalDevice {
        self.shared.physical_device
    }

    pub fn queue_family_index(&self) -> u32 {
        self.shared.queue_family_index
    }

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

    /// The shared allocator.
    pub fn allocator(&self) -> &Arc<Mutex<Allocator>> {
        &self.shared.allocator
    }

    pub(crate) fn lock_allocator(&self) -> Result<MutexGuard<'_, Allocator>> {
        self.shared
            .allocator
            .lock()
            .map_err(|_| Error::invalid("the allocator mutex is poisoned"))
    }

    pub(crate) fn lock_queue(&self) -> Result<MutexGuard<'_, vk::Queue>> {
        self.shared
            .queue
            .lock()
            .map_err(|_| Error::invalid("the queue mutex is poisoned"))
    }

    pub(crate) fn lock_command_pool(&self) -> Result<MutexGuard<'_, vk::CommandPool>> {
        self.shared
            .command_pool
            .lock()
            .map_err(|_| Error::invalid("the command pool mutex is poisoned"))
    }

    /// Whether the validation layer is on for this context (always false when borrowed).
    pub fn validation_enabled(&self) -> bool {
        self.shared.validation_enabled
    }

    /// Validation errors reported so far through this context's messenger.
    pub fn validation_errors(&self) -> u64 {
        self.shared.validation.errors()
    }

    /// Validation warnings reported so far.
    pub fn validation_warnings(&self) -> u64 {
        self.shared.validation.warnings()
    }

    /// Names a Vulkan object for debuggers and validation messages (no-op without debug utils).
    pub fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(debug_utils) = &self.shared.debug_utils else {
            return;
        };
        let Ok(name) = CString::new(name) else {
            return;
        };
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // SAFETY: the handle belongs to this device; a failure to name is harmless.
        let _ = unsafe { debug_utils.set_debug_utils_object_name(&info) };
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

    /// Waits until the device is idle.
    pub fn wait_idle(&self) -> Result<()> {
        let _queue = self.lock_queue()?;
        // SAFETY: valid device; the queue lock keeps the library's own submissions out.
        unsafe { self.shared.device.device_wait_idle() }.vk("vkDeviceWaitIdle")
    }
}

struct Assembly {
    entry: ash::Entry,
    instance: ash::Instance,
    physical_device: vk::PhysicalDevice,
    device: ash::Device,
    queue_family_index: u32,
    queue: Option<vk::Queue>,
    allocator: Option<Arc<Mutex<Allocator>>>,
    debug_utils_enabled: bool,
    features: OptionalFeatures,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    validation: Box<ValidationCounter>,
    validation_enabled: bool,
    owns_handles: bool,
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: every resource holds a clone of the context, so none is alive any more; the
        // allocator goes before the device it allocates from.
        unsafe {
            if self.owns_handles {
                let _ = self.device.device_wait_idle();
            } else if let Ok(queue) = self.queue.get_mut() {
                // A host's other queues are its own business (and not ours to synchronise).
                let _ = self.device.queue_wait_idle(*queue);
            }
            if let Ok(pool) = self.command_pool.get_mut() {
                self.device.destroy_command_pool(*pool, None);
            }
            ManuallyDrop::drop(&mut self.allocator);
            if self.owns_handles {
                self.device.destroy_device(None);
                if let Some((loader, messenger)) = self.messenger.take() {
                    loader.destroy_debug_utils_messenger(messenger, None);
                }
                self.instance.destroy_instance(None);
            }
        }
    }
}

fn has_debug_utils(entry: &ash::Entry) -> bool {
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

type InstanceParts = (
    ash::Instance,
    Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    bool,
);

fn create_instance(
    entry: &ash::Entry,
    desc: &ContextDesc,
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
    let validation = match desc.validation {
        Validation::Off => false,
        Validation::IfAvailable => has_layer,
        Validation::Required if has_layer => true,
        Validation::Required => {
            return Err(Error::Missing {
                kind: "layer",
                name: VALIDATION_LAYER.to_string_lossy().into_owned(),
            })
        }
    };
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
    if validation && desc.synchronization_validation {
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

/// A physical device with Vulkan 1.3, the features the renderers need and a graphics+compute
/// queue family, ranked discrete > integrated > virtual > CPU.
fn pick_physical_device(
    instance: &ash::Instance,
    filter: Option<&str>,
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
        if features13.dynamic_rendering == 0
            || features13.synchronization2 == 0
            || features13.maintenance4 == 0
        {
            rejected.push(format!(
                "{name}: needs dynamicRendering, synchronization2 and maintenance4"
            ));
            continue;
        }
        let families =
            unsafe { instance.get_physical_device_queue_family_properties(physical_device) };
        let wanted = vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE;
        let Some(family) = families.iter().position(|f| f.queue_flags.contains(wanted)) else {
            rejected.push(format!("{name}: no graphics+compute queue family"));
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

fn create_device(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
    queue_family_index: u32,
) -> Result<(ash::Device, OptionalFeatures)> {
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
    let optional = OptionalFeatures {
        pipeline_statistics_query: supported.features.pipeline_statistics_query != 0,
        host_query_reset: supported12.host_query_reset != 0,
        memory_budget: has_extension(ash::ext::memory_budget::NAME),
    };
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
    let device =
        unsafe { instance.create_device(physical_device, &info, None) }.vk("vkCreateDevice")?;
    Ok((device, optional))
}

//! The Vulkan context: the [`Context`] type, the state its clones share (instance, physical
//! device, device, one graphics+compute queue, the allocator and a command pool for the
//! library's own one-shot submissions) and its accessors.
//!
//! Either the library creates everything ([`Context::new`], from a [`ContextDesc`]) or a host
//! lends its handles ([`Context::from_host`], in [`super::host`]); only what the library created
//! is destroyed when the last clone of the context goes away. Creation is split by concept:
//! [`super::instance`] (layers, validation, the debug messenger), [`super::physical_device`]
//! (choice, properties, limits and feature queries), [`super::device`] (the logical device and
//! its required features).

mod frames;
mod from_host;
mod queries;

use std::ffi::CString;
use std::mem::ManuallyDrop;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use ash::vk;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

use super::debug::ValidationCounter;
use super::device::create_device;
use super::host::{destroy_if_owned, wait_before_teardown};
use super::instance::{create_instance, destroy_instance, has_debug_utils, Messenger};
use super::ledger::{Ledger, ResourceReport};
use super::physical_device::{pick_physical_device, supported_optional_features};
use super::retire::Retirement;
use crate::error::{Error, Result, VkContext};

// Paths of `dvr::vulkan::context` from before these items had modules of their own.
pub use super::host::HostHandles;
pub use super::instance::Validation;
pub use super::physical_device::OptionalFeatures;
pub(crate) use frames::FrameSlots;

/// How the library creates its own context.
#[derive(Clone, Debug)]
pub struct ContextDesc {
    /// Validation layer policy. Default: `IfAvailable` in debug builds, `Off` in release; the
    /// environment variable `DVR_VALIDATION` overrides it ([`ContextDesc::from_env`]).
    pub validation: Validation,
    /// Also enable the layer's synchronization validation (only with validation on).
    pub synchronization_validation: bool,
    /// A case-insensitive substring of the device name to pick; default: `DVR_DEVICE`.
    pub device_filter: Option<String>,
    /// A cap on what the library allocates ([`Context::set_memory_budget`]); default:
    /// `DVR_MEMORY_BUDGET`.
    pub memory_budget: Option<u64>,
}

impl Default for ContextDesc {
    /// [`ContextDesc::from_env`], an invalid variable ignored (the build's default stands).
    fn default() -> Self {
        Self::from_env().unwrap_or_else(|_| Self {
            validation: Self::build_default_validation(),
            synchronization_validation: true,
            device_filter: None,
            memory_budget: None,
        })
    }
}

impl ContextDesc {
    /// The description the environment asks for: `DVR_VALIDATION` = `0`/`off`, `1`/`on` or
    /// `required` (unset or empty: on in debug builds where the layer is installed, off in
    /// release), `DVR_DEVICE` = a substring of the device's name, `DVR_MEMORY_BUDGET` = bytes
    /// the library may allocate on the device (`K`, `M` or `G` for binary multiples). Any other
    /// `DVR_VALIDATION`, or a `DVR_DEVICE` that is not UTF-8, is an error.
    pub fn from_env() -> Result<Self> {
        let var = |name: &str| match std::env::var(name) {
            Ok(value) => Ok(Some(value).filter(|v| !v.is_empty())),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => {
                Err(Error::invalid(format!("{name} is not valid UTF-8")))
            }
        };
        let validation = match var("DVR_VALIDATION")?.as_deref() {
            None => Self::build_default_validation(),
            Some("0" | "off") => Validation::Off,
            Some("1" | "on") => Validation::IfAvailable,
            Some("required") => Validation::Required,
            Some(other) => {
                return Err(Error::invalid(format!(
                    "DVR_VALIDATION={other:?}: expected 0, off, 1, on or required"
                )))
            }
        };
        Ok(Self {
            validation,
            synchronization_validation: true,
            device_filter: var("DVR_DEVICE")?,
            memory_budget: var("DVR_MEMORY_BUDGET")?
                .map(|text| parse_bytes(&text))
                .transpose()?,
        })
    }

    fn build_default_validation() -> Validation {
        if cfg!(debug_assertions) {
            Validation::IfAvailable
        } else {
            Validation::Off
        }
    }

    /// Validation required, with synchronization validation: what tests use.
    pub fn for_tests() -> Self {
        Self {
            validation: Validation::Required,
            ..Self::default()
        }
    }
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
    /// The host's pipeline cache (null: none); borrowed, never destroyed.
    pub(crate) pipeline_cache: vk::PipelineCache,
    debug_utils: Option<ash::ext::debug_utils::Device>,
    messenger: Option<Messenger>,
    // Boxed so the messenger's user-data pointer stays valid however `Shared` moves.
    validation: Box<ValidationCounter>,
    validation_enabled: bool,
    owns_handles: bool,
    /// What the library holds on the device (images, buffers, pipelines).
    pub(crate) ledger: Mutex<Ledger>,
    /// The memory budget set with [`Context::set_memory_budget`]; `u64::MAX`: none.
    budget_cap: AtomicU64,
    /// What was dropped while frames that may name it are in flight (`retire`).
    pub(crate) retirement: Mutex<Retirement>,
}

impl Shared {
    pub(crate) fn allocator(&self) -> &Mutex<Allocator> {
        &self.allocator
    }
}

/// `DVR_MEMORY_BUDGET`'s bytes: a whole number, optionally followed by `K`, `M` or `G`
/// (powers of 1024).
fn parse_bytes(text: &str) -> Result<u64> {
    let trimmed = text.trim();
    let (digits, shift) = match trimmed.chars().last().map(|c| c.to_ascii_uppercase()) {
        Some('K') => (&trimmed[..trimmed.len() - 1], 10),
        Some('M') => (&trimmed[..trimmed.len() - 1], 20),
        Some('G') => (&trimmed[..trimmed.len() - 1], 30),
        _ => (trimmed, 0),
    };
    digits
        .parse::<u64>()
        .ok()
        .and_then(|n| n.checked_mul(1u64 << shift))
        .filter(|&n| n > 0)
        .ok_or_else(|| {
            Error::invalid(format!(
                "DVR_MEMORY_BUDGET={text:?}: expected a positive number of bytes, e.g. 512M or 2G"
            ))
        })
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
        let (instance, messenger_handles, validation_enabled) = create_instance(
            &entry,
            desc.validation,
            desc.synchronization_validation,
            &validation,
        )?;
        // From here on, a failure must destroy the instance (and the messenger) we made.
        let cleanup_instance = |instance: &ash::Instance, messenger: &Option<Messenger>| {
            // SAFETY: nothing else was created from this instance yet.
            unsafe { destroy_instance(instance, messenger.as_ref()) };
        };
        let picked = pick_physical_device(&instance, desc.device_filter.as_deref());
        let (physical_device, queue_family_index) = match picked {
            Ok(picked) => picked,
            Err(e) => {
                cleanup_instance(&instance, &messenger_handles);
                return Err(e);
            }
        };
        let created =
            supported_optional_features(&instance, physical_device).and_then(|features| {
                create_device(&instance, physical_device, queue_family_index, features)
                    .map(|device| (device, features))
            });
        let (device, features) = match created {
            Ok(created) => created,
            Err(e) => {
                cleanup_instance(&instance, &messenger_handles);
                return Err(e);
            }
        };
        let debug_utils_enabled = messenger_handles.is_some() || has_debug_utils(&entry);
        let ctx = Self::assemble(Assembly {
            entry,
            instance,
            physical_device,
            device,
            queue_family_index,
            queue: None,
            allocator: None,
            debug_utils_enabled,
            features,
            pipeline_cache: vk::PipelineCache::null(),
            messenger: messenger_handles,
            validation,
            validation_enabled,
            owns_handles: true,
        })?;
        ctx.set_memory_budget(desc.memory_budget);
        Ok(ctx)
    }

    pub(super) fn assemble(parts: Assembly) -> Result<Self> {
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
            pipeline_cache,
            messenger,
            validation,
            validation_enabled,
            owns_handles,
        } = parts;
        // SAFETY: the handles are valid (created above, or guaranteed by `from_host`'s caller).
        let ((properties, memory_properties), queue) = unsafe {
            (
                super::physical_device::properties(&instance, physical_device),
                queue.unwrap_or_else(|| device.get_device_queue(queue_family_index, 0)),
            )
        };
        let destroy_owned = || {
            // SAFETY: on this error path nothing else was made from these handles.
            unsafe { destroy_if_owned(owns_handles, &instance, &device, messenger.as_ref()) };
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
            pipeline_cache,
            debug_utils,
            messenger,
            validation,
            validation_enabled,
            owns_handles,
            ledger: Mutex::new(Ledger::default()),
            budget_cap: AtomicU64::new(u64::MAX),
            retirement: Mutex::new(Retirement::default()),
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

    /// What the library holds on this device now: every live image and buffer made through
    /// this context (or its clones), with its role and size, and the pipelines by name.
    pub fn resources(&self) -> ResourceReport {
        self.lock_ledger().map(|l| l.report()).unwrap_or_default()
    }

    pub(crate) fn lock_ledger(&self) -> Result<MutexGuard<'_, Ledger>> {
        self.shared
            .ledger
            .lock()
            .map_err(|_| Error::invalid("the resource ledger's mutex is poisoned"))
    }

    /// Caps what the library may allocate on this device at `bytes` in all (`None`: no cap
    /// beyond the device's own budget). Allocations already made count against it.
    pub fn set_memory_budget(&self, bytes: Option<u64>) {
        self.shared
            .budget_cap
            .store(bytes.unwrap_or(u64::MAX), Ordering::Relaxed);
    }

    /// The cap of [`Self::set_memory_budget`].
    pub fn memory_budget(&self) -> Option<u64> {
        Some(self.shared.budget_cap.load(Ordering::Relaxed)).filter(|&b| b != u64::MAX)
    }

    /// Bytes the library may still allocate: the device's remaining budget
    /// (`VK_EXT_memory_budget`, which counts what is already allocated; else the largest
    /// device-local heap less what this context holds), within the cap of
    /// [`Self::set_memory_budget`].
    pub fn available_bytes(&self) -> u64 {
        let held = self.lock_ledger().map(|l| l.allocated()).unwrap_or(0);
        let device = if self.shared.features.memory_budget {
            self.device_local_bytes()
        } else {
            self.device_local_bytes().saturating_sub(held)
        };
        let cap = self.shared.budget_cap.load(Ordering::Relaxed);
        device.min(cap.saturating_sub(held))
    }

    /// Refuses `bytes` more for `what` when they exceed [`Self::available_bytes`], with
    /// [`Error::OutOfMemoryBudget`]: what is needed and what is available.
    pub fn check_budget(&self, what: &str, bytes: u64) -> Result<()> {
        let available = self.available_bytes();
        if bytes > available {
            return Err(Error::OutOfMemoryBudget {
                what: what.to_owned(),
                needed: bytes,
                available,
                cap: self.memory_budget(),
            });
        }
        Ok(())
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

    /// Waits until the context's queue (the host's, for a borrowed one) is idle.
    pub fn wait_queue_idle(&self) -> Result<()> {
        let queue = self.lock_queue()?;
        // SAFETY: valid queue; the lock keeps the library's own submissions out, and a host
        // does not submit to it from another thread at the same time (`HostHandles::queue`).
        unsafe { self.shared.device.queue_wait_idle(*queue) }.vk("vkQueueWaitIdle")
    }

    /// Runs `submit` with the context's queue, locked against the library's own submissions:
    /// how a host that did not lend its queue (a context from [`Context::new`]) submits the
    /// frames it records the library's commands into.
    pub fn with_queue<T>(&self, submit: impl FnOnce(vk::Queue) -> T) -> Result<T> {
        let queue = self.lock_queue()?;
        Ok(submit(*queue))
    }

    /// Waits until the device is idle.
    pub fn wait_idle(&self) -> Result<()> {
        let _queue = self.lock_queue()?;
        // SAFETY: valid device; the queue lock keeps the library's own submissions out.
        unsafe { self.shared.device.device_wait_idle() }.vk("vkDeviceWaitIdle")
    }
}

/// Everything [`Context::assemble`] puts together, from [`Context::new`] or
/// [`Context::from_host`].
pub(super) struct Assembly {
    pub(super) entry: ash::Entry,
    pub(super) instance: ash::Instance,
    pub(super) physical_device: vk::PhysicalDevice,
    pub(super) device: ash::Device,
    pub(super) queue_family_index: u32,
    /// The host's queue; `None`: queue 0 of `queue_family_index`.
    pub(super) queue: Option<vk::Queue>,
    /// The host's allocator; `None`: the library makes its own.
    pub(super) allocator: Option<Arc<Mutex<Allocator>>>,
    pub(super) debug_utils_enabled: bool,
    pub(super) features: OptionalFeatures,
    pub(super) pipeline_cache: vk::PipelineCache,
    pub(super) messenger: Option<Messenger>,
    pub(super) validation: Box<ValidationCounter>,
    pub(super) validation_enabled: bool,
    /// Whether the instance, device and messenger are the library's to destroy.
    pub(super) owns_handles: bool,
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: every resource holds a clone of the context, so none is alive any more; the
        // allocator goes before the device it allocates from.
        unsafe {
            let queue = self.queue.get_mut().ok().map(|queue| *queue);
            wait_before_teardown(self.owns_handles, &self.device, queue);
            // The device is idle: what waited for frames in flight goes now.
            if let Ok(retirement) = self.retirement.get_mut() {
                let handles = retirement.drain();
                super::retire::destroy(&self.device, &self.allocator, &self.ledger, handles);
            }
            if let Ok(pool) = self.command_pool.get_mut() {
                self.device.destroy_command_pool(*pool, None);
            }
            ManuallyDrop::drop(&mut self.allocator);
            let messenger = self.messenger.take();
            destroy_if_owned(
                self.owns_handles,
                &self.instance,
                &self.device,
                messenger.as_ref(),
            );
        }
    }
}

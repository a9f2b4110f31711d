//! The viewer's Vulkan objects, made as a host engine makes its own: an instance with the
//! window system's surface extensions (and the validation layer when `DVR_VALIDATION` asks),
//! the window's surface, a Vulkan 1.3 device that can present to it with `VK_KHR_swapchain`
//! beside what dvr needs, one queue and a command pool. dvr gets them through
//! `Context::from_host` and destroys none of them; [`Gpu`]'s drop does, after the device is
//! idle, in reverse order of creation. The viewer allocates no memory of its own (its images
//! are the swapchain's), so it lends no allocator and dvr makes its own.

use std::ffi::{c_char, CStr};

use dvr::ash::{self, vk};
use dvr::error::VkContext;
use dvr::vulkan::debug::{messenger_info, ValidationCounter};
use dvr::vulkan::physical_device::{pick_physical_device_for, HostNeeds};
use dvr::vulkan::{required_device_features, Context, ContextDesc, HostHandles};
use dvr::{Error, Result};
use raw_window_handle::{HasDisplayHandle, HasWindowHandle};

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// The instance, the surface, the device and what the frames are made from.
pub struct Gpu {
    pub entry: ash::Entry,
    pub instance: ash::Instance,
    pub surface_loader: ash::khr::surface::Instance,
    pub surface: vk::SurfaceKHR,
    pub physical_device: vk::PhysicalDevice,
    pub device: ash::Device,
    pub queue_family_index: u32,
    pub queue: vk::Queue,
    pub command_pool: vk::CommandPool,
    messenger: Option<(ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT)>,
    // Boxed: the messenger holds its address.
    validation: Box<ValidationCounter>,
}

impl Gpu {
    /// Makes everything for `window`, whose surface it creates.
    pub fn new(window: &(impl HasDisplayHandle + HasWindowHandle)) -> Result<Self> {
        let display = window
            .display_handle()
            .map_err(|e| Error::invalid(format!("the window has no display handle: {e}")))?
            .as_raw();
        let window_handle = window
            .window_handle()
            .map_err(|e| Error::invalid(format!("the window has no handle: {e}")))?
            .as_raw();
        // SAFETY: loading the system's loader is its documented use.
        let entry = unsafe { ash::Entry::load() }.map_err(|e| Error::Loader(e.to_string()))?;
        let validation = Box::<ValidationCounter>::default();
        let (instance, messenger) = create_instance(&entry, display, &validation)?;
        let surface_loader = ash::khr::surface::Instance::new(&entry, &instance);
        // From here on a failure destroys what was made, through `Partial`'s drop.
        let mut partial = Partial {
            instance: Some((instance.clone(), messenger)),
            surface: None,
            surface_loader: surface_loader.clone(),
        };
        // SAFETY: the handles come from a live window, which outlives the surface (the viewer
        // drops its Gpu before the window).
        let surface =
            unsafe { ash_window::create_surface(&entry, &instance, display, window_handle, None) }
                .vk("vkCreate*SurfaceKHR")?;
        partial.surface = Some(surface);
        let (physical_device, queue_family_index) =
            pick_device(&instance, &surface_loader, surface)?;
        let needed = required_device_features();
        let mut features13 = needed.vulkan13();
        let extensions: Vec<*const c_char> = needed
            .extensions()
            .iter()
            .chain([&ash::khr::swapchain::NAME])
            .map(|n| n.as_ptr())
            .collect();
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family_index)
            .queue_priorities(&priorities)];
        // SAFETY: a valid physical device; the create info lives until the call returns.
        let device = unsafe {
            instance.create_device(
                physical_device,
                &vk::DeviceCreateInfo::default()
                    .queue_create_infos(&queues)
                    .enabled_extension_names(&extensions)
                    .push_next(&mut features13),
                None,
            )
        }
        .vk("vkCreateDevice")?;
        // SAFETY: the queue exists (one was asked for); the pool's create info is valid.
        let (queue, pool) = unsafe {
            let queue = device.get_device_queue(queue_family_index, 0);
            let pool = device.create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(queue_family_index)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            );
            (queue, pool)
        };
        let command_pool = match pool {
            Ok(pool) => pool,
            Err(result) => {
                // SAFETY: nothing was made from the device.
                unsafe { device.destroy_device(None) };
                return Err(Error::from_vk("vkCreateCommandPool", result));
            }
        };
        let messenger = partial.instance.take().and_then(|(_, m)| m);
        partial.surface = None;
        Ok(Self {
            entry,
            instance,
            surface_loader,
            surface,
            physical_device,
            device,
            queue_family_index,
            queue,
            command_pool,
            messenger,
            validation,
        })
    }

    /// dvr's context over these handles, with `DVR_MEMORY_BUDGET`'s cap.
    pub fn context(&self) -> Result<Context> {
        let budget = ContextDesc::from_env()?.memory_budget;
        // SAFETY: the handles are valid, belong together and outlive the context: the viewer
        // drops every renderer and the context before its Gpu.
        let ctx = unsafe {
            Context::from_host(HostHandles {
                entry: self.entry.clone(),
                instance: self.instance.clone(),
                physical_device: self.physical_device,
                device: self.device.clone(),
                enabled_features: required_device_features(),
                queue_family_index: self.queue_family_index,
                queue: self.queue,
                allocator: None,
                debug_utils_enabled: self.messenger.is_some(),
                pipeline_cache: vk::PipelineCache::null(),
            })
        }?;
        ctx.set_memory_budget(budget);
        Ok(ctx)
    }

    /// Errors the validation layer reported so far (0 without the layer).
    pub fn validation_errors(&self) -> u64 {
        self.validation.errors()
    }

    /// Waits until the device is idle.
    pub fn wait_idle(&self) -> Result<()> {
        // SAFETY: a valid device; the viewer submits from this thread only.
        unsafe { self.device.device_wait_idle() }.vk("vkDeviceWaitIdle")
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        // SAFETY: everything made from the device (swapchain, frames, dvr's objects) is gone
        // by now; these are the last handles, destroyed once, in reverse order of creation.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_command_pool(self.command_pool, None);
            self.device.destroy_device(None);
            self.surface_loader.destroy_surface(self.surface, None);
            if let Some((loader, handle)) = self.messenger.take() {
                loader.destroy_debug_utils_messenger(handle, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// What [`Gpu::new`] made before it failed, destroyed on drop.
struct Partial {
    instance: Option<(ash::Instance, Option<Messenger>)>,
    surface: Option<vk::SurfaceKHR>,
    surface_loader: ash::khr::surface::Instance,
}

type Messenger = (ash::ext::debug_utils::Instance, vk::DebugUtilsMessengerEXT);

impl Drop for Partial {
    fn drop(&mut self) {
        // SAFETY: nothing else was made from the instance.
        unsafe {
            if let Some(surface) = self.surface.take() {
                self.surface_loader.destroy_surface(surface, None);
            }
            if let Some((instance, messenger)) = self.instance.take() {
                if let Some((loader, handle)) = messenger {
                    loader.destroy_debug_utils_messenger(handle, None);
                }
                instance.destroy_instance(None);
            }
        }
    }
}

/// A Vulkan 1.3 instance with the surface extensions of `display`, and the validation layer
/// and a messenger feeding `counter` when `DVR_VALIDATION` asks for them.
fn create_instance(
    entry: &ash::Entry,
    display: raw_window_handle::RawDisplayHandle,
    counter: &ValidationCounter,
) -> Result<(ash::Instance, Option<Messenger>)> {
    let surface_extensions = ash_window::enumerate_required_extensions(display)
        .vk("vkEnumerateInstanceExtensionProperties (surface)")?;
    // SAFETY: enumerating layers and extensions has no preconditions.
    let (layers, extensions) = unsafe {
        (
            entry
                .enumerate_instance_layer_properties()
                .vk("vkEnumerateInstanceLayerProperties")?,
            entry
                .enumerate_instance_extension_properties(None)
                .vk("vkEnumerateInstanceExtensionProperties")?,
        )
    };
    let has_layer = layers
        .iter()
        .any(|l| l.layer_name_as_c_str() == Ok(VALIDATION_LAYER));
    let validation = ContextDesc::from_env()?.validation.enabled(has_layer)?;
    let debug_utils = validation
        && extensions
            .iter()
            .any(|e| e.extension_name_as_c_str() == Ok(ash::ext::debug_utils::NAME));
    let mut names: Vec<*const c_char> = surface_extensions.to_vec();
    if debug_utils {
        names.push(ash::ext::debug_utils::NAME.as_ptr());
    }
    let layer_names: Vec<*const c_char> = if validation {
        vec![VALIDATION_LAYER.as_ptr()]
    } else {
        Vec::new()
    };
    let app = vk::ApplicationInfo::default()
        .application_name(c"dvr view")
        .engine_name(c"dvr")
        .api_version(vk::API_VERSION_1_3);
    let info = vk::InstanceCreateInfo::default()
        .application_info(&app)
        .enabled_layer_names(&layer_names)
        .enabled_extension_names(&names);
    // SAFETY: the create info and what it points to live until the call returns.
    let instance = unsafe { entry.create_instance(&info, None) }.vk("vkCreateInstance")?;
    if !debug_utils {
        return Ok((instance, None));
    }
    let loader = ash::ext::debug_utils::Instance::new(entry, &instance);
    // SAFETY: a valid instance; the counter outlives the messenger (both are the Gpu's).
    match unsafe { loader.create_debug_utils_messenger(&messenger_info(counter), None) } {
        Ok(handle) => Ok((instance, Some((loader, handle)))),
        Err(result) => {
            // SAFETY: nothing else was made from the instance.
            unsafe { instance.destroy_instance(None) };
            Err(Error::from_vk("vkCreateDebugUtilsMessengerEXT", result))
        }
    }
}

/// The device `dvr render` would choose (discrete GPUs first, `DVR_DEVICE` filtering by
/// name) among those with `VK_KHR_swapchain` and a graphics+compute queue family that
/// presents to `surface`.
fn pick_device(
    instance: &ash::Instance,
    surface_loader: &ash::khr::surface::Instance,
    surface: vk::SurfaceKHR,
) -> Result<(vk::PhysicalDevice, u32)> {
    let filter = ContextDesc::from_env()?.device_filter;
    let presents = |device: vk::PhysicalDevice, family: u32| {
        // SAFETY: the device is this instance's and the surface too.
        unsafe { surface_loader.get_physical_device_surface_support(device, family, surface) }
            .unwrap_or(false)
    };
    pick_physical_device_for(
        instance,
        filter.as_deref(),
        &HostNeeds {
            extensions: &[ash::khr::swapchain::NAME],
            family: Some(&presents),
            family_lack: "no queue presents to the window",
        },
    )
}

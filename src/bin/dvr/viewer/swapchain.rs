//! The window's swapchain: the surface's preferred format (BGRA and sRGB included: dvr renders
//! into any colour format it can blend into), the present mode asked for (FIFO by default),
//! the window's size, and per image a view and the semaphore its presentation waits on (one
//! per image, not per frame in flight, so a semaphore is never signalled again before the
//! presentation that waits on it). Recreated whole, from the old one, on resize.

use dvr::ash::{self, vk};
use dvr::error::VkContext;
use dvr::{Error, Result};

use super::gpu::Gpu;

/// How frames are presented (`--present`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum PresentChoice {
    /// Wait for vertical blank; never tears (always supported).
    Fifo,
    /// Replace the queued image at vertical blank: no tearing, no waiting.
    Mailbox,
    /// Present at once; may tear.
    Immediate,
}

impl PresentChoice {
    fn mode(self) -> vk::PresentModeKHR {
        match self {
            Self::Fifo => vk::PresentModeKHR::FIFO,
            Self::Mailbox => vk::PresentModeKHR::MAILBOX,
            Self::Immediate => vk::PresentModeKHR::IMMEDIATE,
        }
    }
}

/// Colour formats the viewer can render into and read back for screenshots, with their colour
/// space; the surface's own order decides among them.
const FORMATS: [vk::Format; 6] = [
    vk::Format::B8G8R8A8_SRGB,
    vk::Format::B8G8R8A8_UNORM,
    vk::Format::R8G8B8A8_SRGB,
    vk::Format::R8G8B8A8_UNORM,
    vk::Format::A2B10G10R10_UNORM_PACK32,
    vk::Format::R16G16B16A16_SFLOAT,
];

pub struct Swapchain {
    loader: ash::khr::swapchain::Device,
    pub handle: vk::SwapchainKHR,
    pub format: vk::Format,
    pub extent: vk::Extent2D,
    pub present_mode: vk::PresentModeKHR,
    pub images: Vec<vk::Image>,
    pub views: Vec<vk::ImageView>,
    /// Signalled by the frame that renders image `i`, waited on by its presentation.
    pub rendered: Vec<vk::Semaphore>,
    device: ash::Device,
}

impl Swapchain {
    /// A swapchain for `gpu`'s surface of `size` (clamped to what the surface allows), made from
    /// `old` when given (which the caller destroys afterwards).
    pub fn new(
        gpu: &Gpu,
        size: vk::Extent2D,
        present: PresentChoice,
        old: vk::SwapchainKHR,
    ) -> Result<Self> {
        let (loader, surface) = (&gpu.surface_loader, gpu.surface);
        // SAFETY: the surface and physical device are the Gpu's.
        let (capabilities, formats, modes) = unsafe {
            (
                loader
                    .get_physical_device_surface_capabilities(gpu.physical_device, surface)
                    .vk("vkGetPhysicalDeviceSurfaceCapabilitiesKHR")?,
                loader
                    .get_physical_device_surface_formats(gpu.physical_device, surface)
                    .vk("vkGetPhysicalDeviceSurfaceFormatsKHR")?,
                loader
                    .get_physical_device_surface_present_modes(gpu.physical_device, surface)
                    .vk("vkGetPhysicalDeviceSurfacePresentModesKHR")?,
            )
        };
        let chosen = formats
            .iter()
            .find(|f| {
                FORMATS.contains(&f.format) && f.color_space == vk::ColorSpaceKHR::SRGB_NONLINEAR
            })
            .ok_or_else(|| {
                Error::invalid(format!(
                    "the window offers none of the colour formats the viewer renders into ({FORMATS:?}): {formats:?}"
                ))
            })?;
        let present_mode = present.mode();
        if !modes.contains(&present_mode) {
            return Err(Error::invalid(format!(
                "--present {present:?}: the window offers only {modes:?}"
            )));
        }
        let usage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC;
        if !capabilities.supported_usage_flags.contains(usage) {
            return Err(Error::invalid(format!(
                "the window's images cannot be rendered to and copied from ({:?})",
                capabilities.supported_usage_flags
            )));
        }
        let extent = if capabilities.current_extent.width != u32::MAX {
            capabilities.current_extent
        } else {
            vk::Extent2D {
                width: size.width.clamp(
                    capabilities.min_image_extent.width,
                    capabilities.max_image_extent.width,
                ),
                height: size.height.clamp(
                    capabilities.min_image_extent.height,
                    capabilities.max_image_extent.height,
                ),
            }
        };
        let mut image_count = capabilities.min_image_count + 1;
        if capabilities.max_image_count > 0 {
            image_count = image_count.min(capabilities.max_image_count);
        }
        let composite = [
            vk::CompositeAlphaFlagsKHR::OPAQUE,
            vk::CompositeAlphaFlagsKHR::INHERIT,
            vk::CompositeAlphaFlagsKHR::PRE_MULTIPLIED,
            vk::CompositeAlphaFlagsKHR::POST_MULTIPLIED,
        ]
        .into_iter()
        .find(|&c| capabilities.supported_composite_alpha.contains(c))
        .unwrap_or(vk::CompositeAlphaFlagsKHR::OPAQUE);
        let swapchain_loader = ash::khr::swapchain::Device::new(&gpu.instance, &gpu.device);
        let info = vk::SwapchainCreateInfoKHR::default()
            .surface(surface)
            .min_image_count(image_count)
            .image_format(chosen.format)
            .image_color_space(chosen.color_space)
            .image_extent(extent)
            .image_array_layers(1)
            .image_usage(usage)
            .image_sharing_mode(vk::SharingMode::EXCLUSIVE)
            .pre_transform(capabilities.current_transform)
            .composite_alpha(composite)
            .present_mode(present_mode)
            .clipped(true)
            .old_swapchain(old);
        // SAFETY: a valid create info for this device's surface.
        let handle =
            unsafe { swapchain_loader.create_swapchain(&info, None) }.vk("vkCreateSwapchainKHR")?;
        let mut swapchain = Self {
            loader: swapchain_loader,
            handle,
            format: chosen.format,
            extent,
            present_mode,
            images: Vec::new(),
            views: Vec::new(),
            rendered: Vec::new(),
            device: gpu.device.clone(),
        };
        // On error from here, the swapchain's drop destroys what was made.
        // SAFETY: the swapchain was just created.
        swapchain.images = unsafe { swapchain.loader.get_swapchain_images(handle) }
            .vk("vkGetSwapchainImagesKHR")?;
        for &image in &swapchain.images.clone() {
            let view_info = vk::ImageViewCreateInfo::default()
                .image(image)
                .view_type(vk::ImageViewType::TYPE_2D)
                .format(chosen.format)
                .subresource_range(
                    vk::ImageSubresourceRange::default()
                        .aspect_mask(vk::ImageAspectFlags::COLOR)
                        .level_count(1)
                        .layer_count(1),
                );
            // SAFETY: valid create infos on this device.
            unsafe {
                let view = gpu
                    .device
                    .create_image_view(&view_info, None)
                    .vk("vkCreateImageView")?;
                swapchain.views.push(view);
                let semaphore = gpu
                    .device
                    .create_semaphore(&vk::SemaphoreCreateInfo::default(), None)
                    .vk("vkCreateSemaphore")?;
                swapchain.rendered.push(semaphore);
            }
        }
        Ok(swapchain)
    }

    /// The next image to render, signalling `acquired` once it may be written; `Ok(None)` when
    /// the swapchain no longer fits the window and must be recreated.
    pub fn acquire(&self, acquired: vk::Semaphore) -> Result<Option<u32>> {
        // SAFETY: a valid swapchain and an unsignalled semaphore with no wait pending.
        match unsafe {
            self.loader
                .acquire_next_image(self.handle, u64::MAX, acquired, vk::Fence::null())
        } {
            Ok((index, false)) => Ok(Some(index)),
            // Suboptimal: the semaphore will be signalled, so the image is rendered and
            // presented, and the swapchain recreated after.
            Ok((index, true)) => Ok(Some(index)),
            Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(None),
            Err(result) => Err(Error::from_vk("vkAcquireNextImageKHR", result)),
        }
    }

    /// Presents image `index` once its frame signalled `rendered[index]`; `Ok(false)` when the
    /// swapchain must be recreated.
    pub fn present(&self, queue: vk::Queue, index: u32) -> Result<bool> {
        let waits = [self.rendered[index as usize]];
        let swapchains = [self.handle];
        let indices = [index];
        let info = vk::PresentInfoKHR::default()
            .wait_semaphores(&waits)
            .swapchains(&swapchains)
            .image_indices(&indices);
        // SAFETY: the image was acquired and its frame submitted with that semaphore.
        match unsafe { self.loader.queue_present(queue, &info) } {
            Ok(false) => Ok(true),
            Ok(true) | Err(vk::Result::ERROR_OUT_OF_DATE_KHR) => Ok(false),
            Err(result) => Err(Error::from_vk("vkQueuePresentKHR", result)),
        }
    }
}

impl Drop for Swapchain {
    fn drop(&mut self) {
        // SAFETY: the caller waited for the device to be idle: no frame uses these any more.
        unsafe {
            for &semaphore in &self.rendered {
                self.device.destroy_semaphore(semaphore, None);
            }
            for &view in &self.views {
                self.device.destroy_image_view(view, None);
            }
            self.loader.destroy_swapchain(self.handle, None);
        }
    }
}

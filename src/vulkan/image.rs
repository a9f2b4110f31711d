//! Images as value-type descriptors (`ImageDesc::new_3d(format, extent).usage(..)`) and owned
//! images with one full view, freed on drop.

use ash::vk;
use gpu_allocator::vulkan::{Allocation, AllocationCreateDesc, AllocationScheme};
use gpu_allocator::MemoryLocation;

use super::ledger::{ResourceEntry, ResourceKind, Role};
use super::retire::Retired;
use super::Context;
use crate::error::{Error, Result, VkContext};

/// The shape, format and use of an image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ImageDesc {
    pub image_type: vk::ImageType,
    pub format: vk::Format,
    pub extent: vk::Extent3D,
    /// Array layers: 1 but for 2D arrays.
    pub layers: u32,
    /// Whether it is a 2D array (viewed as `TYPE_2D_ARRAY`, even with one layer).
    pub array: bool,
    pub usage: vk::ImageUsageFlags,
    /// What it is for, in the resource report (default: a target).
    pub role: Role,
    /// Samples per texel: 1 but for a multisampled attachment.
    pub samples: vk::SampleCountFlags,
}

impl ImageDesc {
    pub fn new_1d(format: vk::Format, width: u32) -> Self {
        Self::new(vk::ImageType::TYPE_1D, format, [width, 1, 1])
    }

    pub fn new_2d(format: vk::Format, [width, height]: [u32; 2]) -> Self {
        Self::new(vk::ImageType::TYPE_2D, format, [width, height, 1])
    }

    pub fn new_3d(format: vk::Format, extent: [u32; 3]) -> Self {
        Self::new(vk::ImageType::TYPE_3D, format, extent)
    }

    /// `layers` 2D images of one size, sampled as one `sampler2DArray`.
    pub fn new_2d_array(format: vk::Format, [width, height]: [u32; 2], layers: u32) -> Self {
        Self {
            layers: layers.max(1),
            array: true,
            ..Self::new(vk::ImageType::TYPE_2D, format, [width, height, 1])
        }
    }

    fn new(image_type: vk::ImageType, format: vk::Format, [w, h, d]: [u32; 3]) -> Self {
        Self {
            image_type,
            format,
            extent: vk::Extent3D {
                width: w,
                height: h,
                depth: d,
            },
            layers: 1,
            array: false,
            usage: vk::ImageUsageFlags::empty(),
            role: Role::Target,
            samples: vk::SampleCountFlags::TYPE_1,
        }
    }

    pub fn usage(mut self, usage: vk::ImageUsageFlags) -> Self {
        self.usage = usage;
        self
    }

    pub fn role(mut self, role: Role) -> Self {
        self.role = role;
        self
    }

    pub fn samples(mut self, samples: vk::SampleCountFlags) -> Self {
        self.samples = samples;
        self
    }

    /// Width, height, depth, and layers for an array: the report's extent.
    fn report_extent(&self) -> Vec<u64> {
        let vk::Extent3D {
            width,
            height,
            depth,
        } = self.extent;
        let mut extent = vec![u64::from(width), u64::from(height), u64::from(depth)];
        if self.array {
            extent.push(u64::from(self.layers));
        }
        extent
    }

    /// The aspect of the image's one subresource: depth and/or stencil for depth and stencil
    /// formats, else colour.
    pub fn aspect(&self) -> vk::ImageAspectFlags {
        format_aspect(self.format)
    }

    fn view_type(&self) -> vk::ImageViewType {
        match self.image_type {
            vk::ImageType::TYPE_1D => vk::ImageViewType::TYPE_1D,
            vk::ImageType::TYPE_3D => vk::ImageViewType::TYPE_3D,
            _ if self.array => vk::ImageViewType::TYPE_2D_ARRAY,
            _ => vk::ImageViewType::TYPE_2D,
        }
    }
}

/// The aspects of `format`: depth and/or stencil for depth and stencil formats, else colour.
pub fn format_aspect(format: vk::Format) -> vk::ImageAspectFlags {
    use vk::Format as F;
    match format {
        F::D16_UNORM | F::D32_SFLOAT | F::X8_D24_UNORM_PACK32 => vk::ImageAspectFlags::DEPTH,
        F::S8_UINT => vk::ImageAspectFlags::STENCIL,
        F::D16_UNORM_S8_UINT | F::D24_UNORM_S8_UINT | F::D32_SFLOAT_S8_UINT => {
            vk::ImageAspectFlags::DEPTH | vk::ImageAspectFlags::STENCIL
        }
        _ => vk::ImageAspectFlags::COLOR,
    }
}

/// The colour subresources of every image of the library: its one mip, all its layers (one
/// but for the 2D arrays of slice stacks).
pub const COLOR_RANGE: vk::ImageSubresourceRange = vk::ImageSubresourceRange {
    aspect_mask: vk::ImageAspectFlags::COLOR,
    base_mip_level: 0,
    level_count: 1,
    base_array_layer: 0,
    layer_count: vk::REMAINING_ARRAY_LAYERS,
};

/// The colour layers of mip 0, for copies.
pub const COLOR_LAYERS: vk::ImageSubresourceLayers = vk::ImageSubresourceLayers {
    aspect_mask: vk::ImageAspectFlags::COLOR,
    mip_level: 0,
    base_array_layer: 0,
    layer_count: 1,
};

/// An image, its memory and a view of all of it.
pub struct Image {
    ctx: Context,
    raw: vk::Image,
    view: vk::ImageView,
    allocation: Option<Allocation>,
    desc: ImageDesc,
    /// Its entry in the context's ledger, once it has memory.
    ledger_id: Option<u64>,
}

impl Image {
    pub fn new(ctx: &Context, desc: ImageDesc, name: &str) -> Result<Self> {
        let device = ctx.device();
        let info = vk::ImageCreateInfo::default()
            .image_type(desc.image_type)
            .format(desc.format)
            .extent(desc.extent)
            .mip_levels(1)
            .array_layers(desc.layers)
            .samples(desc.samples)
            .tiling(vk::ImageTiling::OPTIMAL)
            .usage(desc.usage)
            .sharing_mode(vk::SharingMode::EXCLUSIVE)
            .initial_layout(vk::ImageLayout::UNDEFINED);
        // SAFETY: valid device and create info.
        let raw = unsafe { device.create_image(&info, None) }.vk("vkCreateImage")?;
        let mut image = Self {
            ctx: ctx.clone(),
            raw,
            view: vk::ImageView::null(),
            allocation: None,
            desc,
            ledger_id: None,
        };
        // SAFETY: `raw` was just created on this device.
        let requirements = unsafe { device.get_image_memory_requirements(raw) };
        ctx.check_budget(&format!("the image `{name}`"), requirements.size)?;
        let allocation = ctx
            .lock_allocator()?
            .allocate(&AllocationCreateDesc {
                name,
                requirements,
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|source| Error::Allocation {
                what: "image",
                source,
            })?;
        // SAFETY: memory and offset come from an allocation that fits the requirements.
        unsafe { device.bind_image_memory(raw, allocation.memory(), allocation.offset()) }
            .vk("vkBindImageMemory")?;
        image.allocation = Some(allocation);
        image.ledger_id = Some(ctx.lock_ledger()?.add_resource(ResourceEntry {
            role: desc.role,
            label: name.to_owned(),
            kind: ResourceKind::Image,
            format: Some(desc.format),
            extent: desc.report_extent(),
            bytes: requirements.size,
        }));
        let view_info = vk::ImageViewCreateInfo::default()
            .image(raw)
            .view_type(desc.view_type())
            .format(desc.format)
            .subresource_range(vk::ImageSubresourceRange {
                aspect_mask: desc.aspect(),
                ..COLOR_RANGE
            });
        // SAFETY: the image is bound to memory and the view matches its type and format.
        image.view =
            unsafe { device.create_image_view(&view_info, None) }.vk("vkCreateImageView")?;
        ctx.set_name(raw, name);
        ctx.set_name(image.view, name);
        Ok(image)
    }

    pub fn raw(&self) -> vk::Image {
        self.raw
    }

    pub fn view(&self) -> vk::ImageView {
        self.view
    }

    pub fn desc(&self) -> &ImageDesc {
        &self.desc
    }

    pub fn extent(&self) -> vk::Extent3D {
        self.desc.extent
    }

    /// The usage it was created with.
    pub fn usage(&self) -> vk::ImageUsageFlags {
        self.desc.usage
    }

    pub fn format(&self) -> vk::Format {
        self.desc.format
    }
}

impl Drop for Image {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can name it (`retire`).
        let view = (self.view != vk::ImageView::null()).then_some(Retired::ImageView(self.view));
        let handles = view
            .into_iter()
            .chain([Retired::Image(self.raw)])
            .chain(self.allocation.take().map(Retired::Memory))
            .chain(self.ledger_id.map(Retired::LedgerResource))
            .collect();
        self.ctx.retire(handles);
    }
}

/// A texture's image and sampler held by what samples them (a renderer): the last holder's
/// drop retires them.
pub struct SharedTexture {
    pub(crate) _image: std::sync::Arc<Image>,
    pub(crate) _sampler: std::sync::Arc<super::Sampler>,
}

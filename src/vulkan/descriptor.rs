//! A descriptor set with its own layout and pool: each renderer owns the few sets it binds.

use ash::vk;

use super::retire::Retired;
use super::{Buffer, Context};
use crate::error::{Result, VkContext};

/// The kind of one binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BindingKind {
    Uniform,
    /// A combined image sampler.
    Sampled,
    StorageBuffer,
    StorageImage,
}

impl BindingKind {
    fn descriptor_type(self) -> vk::DescriptorType {
        match self {
            Self::Uniform => vk::DescriptorType::UNIFORM_BUFFER,
            Self::Sampled => vk::DescriptorType::COMBINED_IMAGE_SAMPLER,
            Self::StorageBuffer => vk::DescriptorType::STORAGE_BUFFER,
            Self::StorageImage => vk::DescriptorType::STORAGE_IMAGE,
        }
    }
}

/// One descriptor set with its own layout and pool.
pub struct DescriptorSet {
    ctx: Context,
    layout: vk::DescriptorSetLayout,
    pool: vk::DescriptorPool,
    set: vk::DescriptorSet,
    bindings: Vec<(u32, BindingKind)>,
}

impl DescriptorSet {
    /// A set whose binding `i` is `bindings[i]`.
    pub fn new(
        ctx: &Context,
        bindings: &[BindingKind],
        stages: vk::ShaderStageFlags,
        name: &str,
    ) -> Result<Self> {
        let numbered: Vec<_> = (0u32..).zip(bindings.iter().copied()).collect();
        Self::with_bindings(ctx, &numbered, stages, name)
    }

    /// A set of the given `(binding, kind)` pairs. Only bindings a shader variant uses belong
    /// in its layout: every binding of a bound set must be written (some drivers read them
    /// all, whatever the shader uses).
    pub fn with_bindings(
        ctx: &Context,
        bindings: &[(u32, BindingKind)],
        stages: vk::ShaderStageFlags,
        name: &str,
    ) -> Result<Self> {
        let device = ctx.device();
        let layout_bindings: Vec<_> = bindings
            .iter()
            .map(|&(binding, kind)| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(binding)
                    .descriptor_type(kind.descriptor_type())
                    .descriptor_count(1)
                    .stage_flags(stages)
            })
            .collect();
        let layout_info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings);
        // SAFETY: valid device and create info.
        let layout = unsafe { device.create_descriptor_set_layout(&layout_info, None) }
            .vk("vkCreateDescriptorSetLayout")?;
        let mut set = Self {
            ctx: ctx.clone(),
            layout,
            pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
            bindings: bindings.to_vec(),
        };
        let sizes: Vec<_> = bindings
            .iter()
            .map(|(_, kind)| {
                vk::DescriptorPoolSize::default()
                    .ty(kind.descriptor_type())
                    .descriptor_count(1)
            })
            .collect();
        let pool_info = vk::DescriptorPoolCreateInfo::default()
            .max_sets(1)
            .pool_sizes(&sizes);
        // SAFETY: valid device and create info.
        set.pool = unsafe { device.create_descriptor_pool(&pool_info, None) }
            .vk("vkCreateDescriptorPool")?;
        let layouts = [layout];
        let alloc_info = vk::DescriptorSetAllocateInfo::default()
            .descriptor_pool(set.pool)
            .set_layouts(&layouts);
        // SAFETY: the pool has room for exactly this set.
        set.set = unsafe { device.allocate_descriptor_sets(&alloc_info) }
            .vk("vkAllocateDescriptorSets")?[0];
        ctx.set_name(set.set, name);
        Ok(set)
    }

    fn kind_of(&self, binding: u32) -> Option<BindingKind> {
        self.bindings
            .iter()
            .find(|(b, _)| *b == binding)
            .map(|(_, kind)| *kind)
    }

    pub fn layout(&self) -> vk::DescriptorSetLayout {
        self.layout
    }

    pub fn raw(&self) -> vk::DescriptorSet {
        self.set
    }

    /// Points binding `binding` at a whole buffer (uniform or storage, as declared).
    pub fn write_buffer(&self, binding: u32, buffer: &Buffer) {
        let Some(kind) = self.kind_of(binding) else {
            return;
        };
        let info = [vk::DescriptorBufferInfo::default()
            .buffer(buffer.raw())
            .range(vk::WHOLE_SIZE)];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.set)
            .dst_binding(binding)
            .descriptor_type(kind.descriptor_type())
            .buffer_info(&info);
        // SAFETY: the set is not in use by pending GPU work when its owner rewrites it.
        unsafe { self.ctx.device().update_descriptor_sets(&[write], &[]) };
    }

    /// Points binding `binding` at an image view (sampled with `sampler`, or storage).
    pub fn write_image(
        &self,
        binding: u32,
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    ) {
        let Some(kind) = self.kind_of(binding) else {
            return;
        };
        let info = [vk::DescriptorImageInfo::default()
            .image_view(view)
            .sampler(sampler)
            .image_layout(layout)];
        let write = vk::WriteDescriptorSet::default()
            .dst_set(self.set)
            .dst_binding(binding)
            .descriptor_type(kind.descriptor_type())
            .image_info(&info);
        // SAFETY: as for `write_buffer`.
        unsafe { self.ctx.device().update_descriptor_sets(&[write], &[]) };
    }
}

impl Drop for DescriptorSet {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can bind it (`retire`).
        self.ctx.retire(vec![
            Retired::DescriptorPool(self.pool),
            Retired::DescriptorSetLayout(self.layout),
        ]);
    }
}

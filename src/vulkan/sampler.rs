//! Samplers, destroyed on drop.

use ash::vk;

use super::retire::Retired;
use super::Context;
use crate::error::{Result, VkContext};

/// A sampler.
pub struct Sampler {
    ctx: Context,
    raw: vk::Sampler,
}

impl Sampler {
    /// Linear filtering with clamp-to-edge on every axis: the trilinear reconstruction of
    /// docs/MODEL.md §1, and linear lookups into transfer-function tables.
    pub fn linear_clamp(ctx: &Context, name: &str) -> Result<Self> {
        Self::new(ctx, vk::Filter::LINEAR, name)
    }

    /// Nearest filtering with clamp-to-edge.
    pub fn nearest_clamp(ctx: &Context, name: &str) -> Result<Self> {
        Self::new(ctx, vk::Filter::NEAREST, name)
    }

    fn new(ctx: &Context, filter: vk::Filter, name: &str) -> Result<Self> {
        let info = vk::SamplerCreateInfo::default()
            .mag_filter(filter)
            .min_filter(filter)
            .mipmap_mode(vk::SamplerMipmapMode::NEAREST)
            .address_mode_u(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_v(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .address_mode_w(vk::SamplerAddressMode::CLAMP_TO_EDGE)
            .max_lod(0.0);
        // SAFETY: valid device and create info.
        let raw = unsafe { ctx.device().create_sampler(&info, None) }.vk("vkCreateSampler")?;
        ctx.set_name(raw, name);
        Ok(Self {
            ctx: ctx.clone(),
            raw,
        })
    }

    pub fn raw(&self) -> vk::Sampler {
        self.raw
    }
}

impl Drop for Sampler {
    fn drop(&mut self) {
        // Destroyed once no frame in flight can sample with it (`retire`).
        self.ctx.retire(vec![Retired::Sampler(self.raw)]);
    }
}

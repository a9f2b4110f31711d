//! The SPIR-V that build.rs compiled from `shaders/`, embedded in the binary. Keys are paths
//! under `shaders/`, with `#variant` for variants (`slicing/slice.frag#scalar`).

use ash::vk;

use super::Context;
use crate::error::{Error, Result, VkContext};

include!(concat!(env!("OUT_DIR"), "/shaders.rs"));

/// The embedded SPIR-V words of shader `name`.
pub fn spirv(name: &str) -> Result<Vec<u32>> {
    let bytes = SPIRV
        .iter()
        .find(|(key, _)| *key == name)
        .map(|(_, bytes)| *bytes)
        .ok_or_else(|| Error::Shader(name.to_string()))?;
    ash::util::read_spv(&mut std::io::Cursor::new(bytes))
        .map_err(|_| Error::Shader(name.to_string()))
}

/// Names of every embedded shader.
pub fn names() -> impl Iterator<Item = &'static str> {
    SPIRV.iter().map(|(key, _)| *key)
}

/// A shader module, destroyed on drop (modules are only needed while pipelines are created).
pub(crate) struct ShaderModule {
    ctx: Context,
    pub(crate) raw: vk::ShaderModule,
}

impl ShaderModule {
    pub(crate) fn new(ctx: &Context, name: &str) -> Result<Self> {
        let words = spirv(name)?;
        let info = vk::ShaderModuleCreateInfo::default().code(&words);
        // SAFETY: valid device; the words are SPIR-V compiled by build.rs.
        let raw =
            unsafe { ctx.device().create_shader_module(&info, None) }.vk("vkCreateShaderModule")?;
        ctx.set_name(raw, name);
        Ok(Self {
            ctx: ctx.clone(),
            raw,
        })
    }
}

impl Drop for ShaderModule {
    fn drop(&mut self) {
        // SAFETY: modules may be destroyed once the pipelines using them are created.
        unsafe { self.ctx.device().destroy_shader_module(self.raw, None) };
    }
}

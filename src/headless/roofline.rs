//! The GPU interface of the fill-rate and blending roofline's shaders (`shaders/bench/`),
//! declared here with the library's other blocks so the reflection test checks them; the
//! roofline's measurement itself is `dvr bench --fill-rate`'s (`src/bin/dvr/bench/`).

use ash::vk;

use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::interface::gpu_block;

/// The roofline's set 0: the volume and the transfer table (the textured variant's).
pub const FILL_BINDINGS: [BindingKind; 2] = [BindingKind::Sampled, BindingKind::Sampled];
/// The stages that read them.
pub const FILL_STAGES: vk::ShaderStageFlags = vk::ShaderStageFlags::from_raw(
    vk::ShaderStageFlags::VERTEX.as_raw() | vk::ShaderStageFlags::FRAGMENT.as_raw(),
);

gpu_block! {
    /// The push constants of `shaders/bench/fill.frag`.
    pub struct FillPush {
        /// x, y: 1 / width, 1 / height; z: 1 / layers; w: sample length over the opacity unit.
        pub scale: [f32; 4],
    }
}

/// The roofline's shaders' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::vulkan::interface::ShaderInterface;
    let numbered = [(0, FILL_BINDINGS[0]), (1, FILL_BINDINGS[1])];
    ["bench/layers.vert", "bench/fill.frag#"]
        .map(|shader| ShaderInterface::new(shader, FILL_STAGES, &numbered).push::<FillPush>())
        .to_vec()
}

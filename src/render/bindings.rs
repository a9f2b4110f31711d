//! The descriptor bindings every renderer shares, declared once. Set 0 of each method's shaders
//! (`shaders/common/frame.glsl`, `shaders/raycast/cast.glsl`) binds:
//!
//! | binding | what |
//! |---|---|
//! | 0 | the frame's uniform block |
//! | 1 | the volume, a `sampler3D` |
//! | 2 | the transfer table, a `sampler1D` |
//! | 4 | precomputed gradients, a `sampler3D` (only when shading uses them) |
//!
//! Bindings 3 and 5 and above are each method's own.

use ash::vk;

use crate::error::Result;
use crate::model::Gradients;
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::{Buffer, BufferDesc, Context};

pub(crate) const UNIFORMS: u32 = 0;
pub(crate) const VOLUME: u32 = 1;
pub(crate) const TRANSFER: u32 = 2;
pub(crate) const GRADIENTS: u32 = 4;

/// A renderer's descriptor set with the shared bindings written, its uniform buffer, and the
/// gradient volume when shading asks for precomputed gradients.
pub(crate) struct SharedBindings {
    pub(crate) set: DescriptorSet,
    pub(crate) uniforms: Buffer,
    pub(crate) gradients: Option<GradientVolume>,
}

impl SharedBindings {
    /// Creates the set with the shared bindings and the method's `own` (binding, kind) pairs,
    /// a host-visible uniform buffer of `uniform_bytes`, and (for `Some(Precomputed)`) the
    /// gradient volume at binding 4. The method writes its own bindings.
    pub(crate) fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        uniform_bytes: u64,
        gradients: Option<Gradients>,
        own: &[(u32, BindingKind)],
        name: &str,
    ) -> Result<Self> {
        let precomputed = gradients == Some(Gradients::Precomputed);
        let mut bindings = vec![
            (UNIFORMS, BindingKind::Uniform),
            (VOLUME, BindingKind::Sampled),
            (TRANSFER, BindingKind::Sampled),
        ];
        if precomputed {
            bindings.push((GRADIENTS, BindingKind::Sampled));
        }
        bindings.extend_from_slice(own);
        let set = DescriptorSet::with_bindings(
            ctx,
            &bindings,
            vk::ShaderStageFlags::VERTEX | vk::ShaderStageFlags::FRAGMENT,
            name,
        )?;
        let uniforms = Buffer::new(
            ctx,
            BufferDesc::upload(uniform_bytes, vk::BufferUsageFlags::UNIFORM_BUFFER),
            &format!("{name} uniforms"),
        )?;
        set.write_buffer(UNIFORMS, &uniforms);
        let sampled = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        set.write_image(
            VOLUME,
            volume.image().view(),
            volume.sampler().raw(),
            sampled,
        );
        set.write_image(
            TRANSFER,
            transfer.image().view(),
            transfer.sampler().raw(),
            sampled,
        );
        let gradients = precomputed
            .then(|| GradientVolume::compute_bound(ctx, volume, &set, GRADIENTS))
            .transpose()?;
        Ok(Self {
            set,
            uniforms,
            gradients,
        })
    }
}

#[cfg(test)]
mod tests {
    use crate::render::raycast::UNIFORM_BYTES;
    use crate::render::slicing::FrameUniforms;
    use crate::vulkan::shaders::spirv;

    /// The size of the uniform block at set 0, binding 0 of shader `name`, from its SPIR-V.
    fn uniform_block_bytes(name: &str) -> usize {
        let words = spirv(name).expect("embedded shader");
        let entry = spirq::ReflectConfig::new()
            .spv(words)
            .ref_all_rscs(true)
            .reflect()
            .expect("reflect");
        let bytes = entry
            .iter()
            .flat_map(|e| e.vars.iter())
            .find_map(|var| match var {
                spirq::var::Variable::Descriptor { desc_bind, ty, .. }
                    if desc_bind.into_inner() == (0, super::UNIFORMS) =>
                {
                    ty.nbyte()
                }
                _ => None,
            });
        bytes.unwrap_or_else(|| panic!("{name} has no uniform block at set 0, binding 0"))
    }

    #[test]
    fn uniform_blocks_match_their_rust_layouts() {
        for name in [
            "slicing/slice.vert#view",
            "slicing/slice.frag#emission",
            "slicing/slice.frag#shadowed_shaded_gradients",
        ] {
            assert_eq!(
                uniform_block_bytes(name) as u64,
                FrameUniforms::BYTES,
                "{name}"
            );
            assert_eq!(
                FrameUniforms::default().to_bytes().len() as u64,
                FrameUniforms::BYTES
            );
        }
        for name in ["raycast/raycast.frag#plain", "raycast/multipass.frag#march"] {
            assert_eq!(uniform_block_bytes(name) as u64, UNIFORM_BYTES, "{name}");
        }
    }
}

//! Samples the GPU's textures at arbitrary coordinates through the renderers' own samplers: the
//! tool tests and accuracy checks use to compare GPU reconstruction with the CPU's.

use ash::vk;

use crate::error::{Error, Result};
use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::cmd_memory_barrier;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::pipeline::Pipeline;
use crate::vulkan::Role;
use crate::vulkan::{Access, Buffer, BufferDesc, Context};

const SHADER: &str = "probe/sample.comp#";

/// The probe's bindings: the texture, the coordinates in, the results out.
const BINDINGS: [BindingKind; 3] = [
    BindingKind::Sampled,
    BindingKind::StorageBuffer,
    BindingKind::StorageBuffer,
];

gpu_block! {
    /// The push constants of `shaders/probe/sample.comp`.
    struct ProbePush {
        count: u32,
    }
}

/// The probe's interface (both variants), for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::vulkan::interface::ShaderInterface;
    vec![ShaderInterface::compute(SHADER, &BINDINGS).push::<ProbePush>()]
}

/// The filtered texel (`.r`, not windowed) of `volume` at each texture coordinate.
pub fn sample_volume(
    ctx: &Context,
    volume: &VolumeTexture,
    coordinates: &[[f32; 3]],
) -> Result<Vec<f32>> {
    let padded: Vec<[f32; 4]> = coordinates
        .iter()
        .map(|&[x, y, z]| [x, y, z, 0.0])
        .collect();
    let results = run_probe(
        ctx,
        &format!("{SHADER}volume"),
        volume.image().view(),
        volume.sampler().raw(),
        &padded,
    )?;
    Ok(results.iter().map(|r| r[0]).collect())
}

/// The filtered RGBA of the transfer table at each 1D texture coordinate `u`.
pub fn sample_table(
    ctx: &Context,
    table: &TransferTexture,
    coordinates: &[f32],
) -> Result<Vec<[f32; 4]>> {
    let padded: Vec<[f32; 4]> = coordinates.iter().map(|&u| [u, 0.0, 0.0, 0.0]).collect();
    run_probe(
        ctx,
        &format!("{SHADER}table"),
        table.image().view(),
        table.sampler().raw(),
        &padded,
    )
}

fn run_probe(
    ctx: &Context,
    shader: &str,
    view: vk::ImageView,
    sampler: vk::Sampler,
    coordinates: &[[f32; 4]],
) -> Result<Vec<[f32; 4]>> {
    let count = u32::try_from(coordinates.len())
        .map_err(|_| Error::invalid("too many probe coordinates"))?;
    if count == 0 {
        return Ok(Vec::new());
    }
    let bytes = u64::from(count) * 16;
    let set = DescriptorSet::new(ctx, &BINDINGS, vk::ShaderStageFlags::COMPUTE, "probe")?;
    let pipeline = Pipeline::compute(ctx, shader, &[set.layout()], push_bytes::<ProbePush>())?;
    let mut input = Buffer::new(
        ctx,
        BufferDesc::upload(bytes, vk::BufferUsageFlags::STORAGE_BUFFER).role(Role::Probe),
        "probe coordinates",
    )?;
    input.write(bytemuck::cast_slice(coordinates))?;
    let output = Buffer::new(
        ctx,
        BufferDesc::readback(bytes, vk::BufferUsageFlags::STORAGE_BUFFER).role(Role::Probe),
        "probe results",
    )?;
    set.write_image(0, view, sampler, vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL);
    set.write_buffer(1, &input);
    set.write_buffer(2, &output);
    ctx.submit_and_wait(|cmd| {
        // SAFETY: `cmd` is recording; the pipeline, set and buffers live until the wait ends.
        unsafe {
            pipeline.bind(cmd, &[set.raw()]);
            pipeline.push_constants(cmd, &ProbePush { count });
            ctx.device().cmd_dispatch(cmd, count.div_ceil(64), 1, 1);
            cmd_memory_barrier(
                ctx.device(),
                cmd,
                Access::ComputeStorageWrite,
                Access::HostRead,
            );
        }
        Ok(())
    })?;
    Ok(output
        .mapped()?
        .chunks_exact(16)
        .map(|c| {
            std::array::from_fn(|i| {
                f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]])
            })
        })
        .collect())
}

//! Samples the GPU's textures at arbitrary coordinates through the renderers' own samplers: the
//! tool tests and accuracy checks use to compare GPU reconstruction with the CPU's.

use ash::vk;

use crate::error::{Error, Result};
use crate::transfer::texture::TransferTexture;
use crate::volume::pool::BrickPool;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::cmd_memory_barrier;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::pipeline::Pipeline;
use crate::vulkan::Role;
use crate::vulkan::{Access, Buffer, BufferDesc, Context};

const SHADER: &str = "probe/sample.comp#";

/// The probe's bindings: the texture (a bricked volume's pool), the coordinates in, the
/// results out; for a bricked volume also its page table and the pool's uniforms (a set has
/// only the bindings its variant reads: every descriptor of a set must be written).
const BINDINGS: [BindingKind; 5] = [
    BindingKind::Sampled,
    BindingKind::StorageBuffer,
    BindingKind::StorageBuffer,
    BindingKind::Sampled,
    BindingKind::Uniform,
];
/// The bindings of the variants that sample one texture.
const TEXTURE_BINDINGS: usize = 3;

gpu_block! {
    /// The push constants of `shaders/probe/sample.comp`.
    struct ProbePush {
        count: u32,
    }
}

/// The probe's interface (both variants), for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::volume::pool::PoolUniforms;
    use crate::vulkan::interface::ShaderInterface;
    let texture = &BINDINGS[..TEXTURE_BINDINGS];
    vec![
        ShaderInterface::compute(format!("{SHADER}volume"), texture).push::<ProbePush>(),
        ShaderInterface::compute(format!("{SHADER}table"), texture).push::<ProbePush>(),
        ShaderInterface::compute(format!("{SHADER}bricked"), &BINDINGS)
            .push::<ProbePush>()
            .uniform::<PoolUniforms>(4),
    ]
}

/// The filtered texel (`.r`, not windowed) of `volume` at each texture coordinate; through
/// the page table for a bricked volume (NaN where a brick is not resident).
pub fn sample_volume(
    ctx: &Context,
    volume: &VolumeTexture,
    coordinates: &[[f32; 3]],
) -> Result<Vec<f32>> {
    if let Some(pool) = volume.bricks() {
        let sampled = sample_bricked(ctx, pool, coordinates)?;
        return Ok(sampled.into_iter().map(|s| s.unwrap_or(f32::NAN)).collect());
    }
    let padded: Vec<[f32; 4]> = coordinates
        .iter()
        .map(|&[x, y, z]| [x, y, z, 0.0])
        .collect();
    let results = run_probe(
        ctx,
        &format!("{SHADER}volume"),
        (volume.image().view(), volume.sampler().raw()),
        (&padded, TEXTURE_BINDINGS),
        |_| Ok(None),
    )?;
    Ok(results.iter().map(|r| r[0]).collect())
}

/// [`sample_volume`] through a bricked volume's page table and pool, at the single image's
/// texture coordinates; `None` where the brick is not resident.
pub fn sample_bricked(
    ctx: &Context,
    pool: &BrickPool,
    coordinates: &[[f32; 3]],
) -> Result<Vec<Option<f32>>> {
    let padded: Vec<[f32; 4]> = coordinates
        .iter()
        .map(|&[x, y, z]| [x, y, z, 0.0])
        .collect();
    let (image, sampler) = pool.pool();
    let results = run_probe(
        ctx,
        &format!("{SHADER}bricked"),
        (image.view(), sampler.raw()),
        (&padded, BINDINGS.len()),
        |set| {
            let (table, nearest) = pool.page_table();
            let layout = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
            set.write_image(3, table.view(), nearest.raw(), layout);
            let uniforms = Buffer::uniform_holding(
                ctx,
                &pool.uniforms(),
                (Role::Probe, "probe pool uniforms"),
            )?;
            set.write_buffer(4, &uniforms);
            Ok(Some(uniforms))
        },
    )?;
    Ok(results
        .iter()
        // A single-channel texel reads (r, 0, 0, 1); a brick not resident (-1, -1, -1, -1).
        .map(|r| (r[1] >= 0.0).then_some(r[0]))
        .collect())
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
        (table.image().view(), table.sampler().raw()),
        (&padded, TEXTURE_BINDINGS),
        |_| Ok(None),
    )
}

/// Samples `probed` at `coordinates` with `shader`; `bind` writes the variant's further
/// bindings and returns what must live until the probe has run.
fn run_probe(
    ctx: &Context,
    shader: &str,
    (view, sampler): (vk::ImageView, vk::Sampler),
    (coordinates, bindings): (&[[f32; 4]], usize),
    bind: impl FnOnce(&DescriptorSet) -> Result<Option<Buffer>>,
) -> Result<Vec<[f32; 4]>> {
    let count = u32::try_from(coordinates.len())
        .map_err(|_| Error::invalid("too many probe coordinates"))?;
    if count == 0 {
        return Ok(Vec::new());
    }
    let bytes = u64::from(count) * 16;
    let kinds = &BINDINGS[..bindings];
    let set = DescriptorSet::new(ctx, kinds, vk::ShaderStageFlags::COMPUTE, "probe")?;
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
    let _bound = bind(&set)?;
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

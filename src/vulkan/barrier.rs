//! Typed access states and the synchronization2 barriers between them: every use of an image
//! or buffer is one [`Access`], mapped once to its (stage, access, layout).

use ash::vk;

use super::image::COLOR_RANGE;

/// How a resource is used at one point of a command buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// Contents not needed (first use, or about to be overwritten).
    Nothing,
    /// Contents not needed, but an earlier frame may still read or write the image as a
    /// sampled texture or an attachment: the transition waits for that (no write-after-read
    /// across frames recorded back to back).
    Reused,
    TransferWrite,
    TransferRead,
    /// Sampled or read by a fragment shader.
    FragmentSampled,
    /// Sampled or read by a compute shader.
    ComputeSampled,
    /// Sampled by any shader stage: the resting state of volumes and lookup tables.
    ShaderSampled,
    /// Written (or read and written) as storage by a compute shader.
    ComputeStorageWrite,
    /// Rendered to, with blending (reads and writes the attachment).
    ColorAttachment,
    /// Depth or stencil tested and written.
    DepthAttachment,
    /// A one-sample depth image written by the resolve of a multisampled one, which runs at
    /// colour attachment output with colour accesses.
    DepthResolve,
    /// A host's depth read by the renderers: sampled by fragment shaders, and bound read-only
    /// as the depth attachment of the host's scope the volume is drawn in.
    DepthSampled,
    /// Read by the host after the GPU wrote it.
    HostRead,
    /// A swapchain image just acquired, contents not needed: the transition waits for the
    /// acquire semaphore, which the submission must wait on at `ALL_COMMANDS`.
    Acquired,
    /// Handed to the presentation engine (which waits on a semaphore, not a stage).
    Present,
}

/// (stage, access, layout) of an [`Access`].
pub fn access_info(access: Access) -> (vk::PipelineStageFlags2, vk::AccessFlags2, vk::ImageLayout) {
    use vk::AccessFlags2 as A;
    use vk::ImageLayout as L;
    use vk::PipelineStageFlags2 as S;
    match access {
        Access::Nothing => (S::NONE, A::NONE, L::UNDEFINED),
        Access::Reused => (
            S::FRAGMENT_SHADER
                | S::ALL_TRANSFER
                | S::COLOR_ATTACHMENT_OUTPUT
                | S::EARLY_FRAGMENT_TESTS
                | S::LATE_FRAGMENT_TESTS,
            A::COLOR_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            L::UNDEFINED,
        ),
        Access::TransferWrite => (S::ALL_TRANSFER, A::TRANSFER_WRITE, L::TRANSFER_DST_OPTIMAL),
        Access::TransferRead => (S::ALL_TRANSFER, A::TRANSFER_READ, L::TRANSFER_SRC_OPTIMAL),
        Access::FragmentSampled => (
            S::FRAGMENT_SHADER,
            A::SHADER_SAMPLED_READ | A::SHADER_STORAGE_READ,
            L::SHADER_READ_ONLY_OPTIMAL,
        ),
        Access::ComputeSampled => (
            S::COMPUTE_SHADER,
            A::SHADER_SAMPLED_READ | A::SHADER_STORAGE_READ,
            L::SHADER_READ_ONLY_OPTIMAL,
        ),
        Access::ShaderSampled => (
            S::VERTEX_SHADER | S::FRAGMENT_SHADER | S::COMPUTE_SHADER,
            A::SHADER_SAMPLED_READ,
            L::SHADER_READ_ONLY_OPTIMAL,
        ),
        Access::ComputeStorageWrite => (
            S::COMPUTE_SHADER,
            A::SHADER_STORAGE_WRITE | A::SHADER_STORAGE_READ,
            L::GENERAL,
        ),
        Access::ColorAttachment => (
            S::COLOR_ATTACHMENT_OUTPUT,
            A::COLOR_ATTACHMENT_WRITE | A::COLOR_ATTACHMENT_READ,
            L::COLOR_ATTACHMENT_OPTIMAL,
        ),
        Access::DepthAttachment => (
            S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            A::DEPTH_STENCIL_ATTACHMENT_READ | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            L::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
        ),
        Access::DepthResolve => (
            S::COLOR_ATTACHMENT_OUTPUT | S::LATE_FRAGMENT_TESTS,
            A::COLOR_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_WRITE,
            L::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
        ),
        Access::DepthSampled => (
            S::FRAGMENT_SHADER | S::EARLY_FRAGMENT_TESTS | S::LATE_FRAGMENT_TESTS,
            A::SHADER_SAMPLED_READ | A::DEPTH_STENCIL_ATTACHMENT_READ,
            L::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
        ),
        Access::HostRead => (S::HOST, A::HOST_READ, L::GENERAL),
        Access::Acquired => (S::ALL_COMMANDS, A::NONE, L::UNDEFINED),
        Access::Present => (S::NONE, A::NONE, L::PRESENT_SRC_KHR),
    }
}

/// An image layout transition and memory dependency from `from` to `to`, whole colour image.
pub fn image_barrier(
    image: vk::Image,
    from: Access,
    to: Access,
) -> vk::ImageMemoryBarrier2<'static> {
    image_barrier_aspect(image, vk::ImageAspectFlags::COLOR, from, to)
}

/// [`image_barrier`] for the given aspect (`DEPTH` for depth images).
pub fn image_barrier_aspect(
    image: vk::Image,
    aspect: vk::ImageAspectFlags,
    from: Access,
    to: Access,
) -> vk::ImageMemoryBarrier2<'static> {
    let (src_stage, src_access, old_layout) = access_info(from);
    let (dst_stage, dst_access, new_layout) = access_info(to);
    vk::ImageMemoryBarrier2::default()
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)
        .old_layout(old_layout)
        .new_layout(new_layout)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(vk::ImageSubresourceRange {
            aspect_mask: aspect,
            ..COLOR_RANGE
        })
}

/// A global memory dependency (buffers) from `from` to `to`.
pub fn memory_barrier(from: Access, to: Access) -> vk::MemoryBarrier2<'static> {
    let (src_stage, src_access, _) = access_info(from);
    let (dst_stage, dst_access, _) = access_info(to);
    vk::MemoryBarrier2::default()
        .src_stage_mask(src_stage)
        .src_access_mask(src_access)
        .dst_stage_mask(dst_stage)
        .dst_access_mask(dst_access)
}

/// Records image barriers.
///
/// # Safety
/// `cmd` must be in the recording state on `device`, and the images' current layouts must be
/// the `from` states' layouts.
pub unsafe fn cmd_image_barriers(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    barriers: &[vk::ImageMemoryBarrier2<'_>],
) {
    let info = vk::DependencyInfo::default().image_memory_barriers(barriers);
    // SAFETY: upheld by the caller.
    unsafe { device.cmd_pipeline_barrier2(cmd, &info) };
}

/// Records one image barrier: all of `image`'s colour from `from` to `to`.
///
/// # Safety
/// As [`cmd_image_barriers`].
pub unsafe fn cmd_image_barrier(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    (from, to): (Access, Access),
) {
    // SAFETY: upheld by the caller.
    unsafe { cmd_image_barriers(device, cmd, &[image_barrier(image, from, to)]) };
}

/// Records one global memory barrier.
///
/// # Safety
/// `cmd` must be in the recording state on `device`.
pub unsafe fn cmd_memory_barrier(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    from: Access,
    to: Access,
) {
    let barriers = [memory_barrier(from, to)];
    let info = vk::DependencyInfo::default().memory_barriers(&barriers);
    // SAFETY: upheld by the caller.
    unsafe { device.cmd_pipeline_barrier2(cmd, &info) };
}

//! Accumulating in an image of one's own, then compositing it onto the host's target.
//!
//! Front-to-back compositing (`under`) needs the destination's alpha to start at 0, and half-
//! angle slicing interleaves its eye passes with light passes: such methods accumulate
//! premultiplied `(C, 1 - T)` in an image of the scene's framebuffer format, then one
//! full-screen pass blends it over the host's target (`C + T dst`), or for x-ray multiplies the
//! target by `T`. Methods whose blend already is that composite (back-to-front `over`, a ray
//! caster's single fragment per pixel) draw straight into the target instead.

use ash::vk;

use super::blend;
use super::renderer::{TargetDesc, TargetView};
use crate::error::Result;
use crate::model::Compositing;
use crate::target::{RenderTarget, TargetFormat};
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier};
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::pipeline::{cmd_set_viewport, GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering_in, Load};
use crate::vulkan::{Access, Context, Sampler};

/// The blend that composites premultiplied `(C, 1 - T)` onto a target: over, or for x-ray the
/// target's colour times `T` (alpha as over in both).
pub(crate) fn composite_blend(compositing: Compositing) -> vk::PipelineColorBlendAttachmentState {
    if compositing == Compositing::XRay {
        blend::attenuate()
    } else {
        blend::over()
    }
}

/// `desc` drawing onto `target`: at its samples per pixel, compatible with the host's scope.
pub(crate) fn onto_target<'a>(desc: GraphicsDesc<'a>, target: &TargetDesc) -> GraphicsDesc<'a> {
    GraphicsDesc {
        samples: target.samples,
        scope_attachments: target.scope_attachments(),
        ..desc
    }
}

/// Begins a scope of dvr's own onto `target`'s region, keeping what it holds.
///
/// # Safety
/// `cmd` is recording outside a rendering scope; `target.image` is in
/// `COLOR_ATTACHMENT_OPTIMAL` and its region lies inside it.
pub(crate) unsafe fn cmd_begin_onto_target(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    target: &TargetView,
) {
    // SAFETY: upheld by the caller.
    unsafe {
        cmd_begin_rendering_in(
            device,
            cmd,
            target.region(),
            &[(target.view, Load::Keep)],
            None,
        )
    };
}

/// Points the viewport and scissor at `target`'s region, in a scope the host began on it.
///
/// # Safety
/// `cmd` is recording inside a rendering scope on `target`.
pub(crate) unsafe fn cmd_set_region(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    target: &TargetView,
) {
    // SAFETY: upheld by the caller.
    unsafe { cmd_set_viewport(device, cmd, target.region()) };
}

/// An accumulation image and the pass that composites it onto the host's target.
pub(crate) struct Accumulation {
    image: RenderTarget,
    set: DescriptorSet,
    sampler: Sampler,
    composite: Pipeline,
    name: String,
}

/// The composite's one binding: the accumulation image.
const BINDINGS: [(u32, BindingKind); 1] = [(0, BindingKind::Sampled)];
const STAGES: vk::ShaderStageFlags = vk::ShaderStageFlags::FRAGMENT;

/// The composite's shaders' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::vulkan::interface::ShaderInterface;
    ["common/fullscreen.vert", "common/composite.frag"]
        .map(|shader| ShaderInterface::new(shader, STAGES, &BINDINGS))
        .to_vec()
}

impl Accumulation {
    /// An image of `format` and the target's size, composited as `compositing` needs.
    pub(crate) fn new(
        ctx: &Context,
        format: TargetFormat,
        target: &TargetDesc,
        compositing: Compositing,
        name: &str,
    ) -> Result<Self> {
        let sampler = Sampler::nearest_clamp(ctx, &format!("{name} accumulation sampler"))?;
        let (image, set) = Self::image_and_set(ctx, (format, target.extent), &sampler, name)?;
        let layouts = [set.layout()];
        let formats = [target.color_format];
        let composite = Pipeline::graphics(
            ctx,
            &onto_target(
                GraphicsDesc::new(
                    "common/fullscreen.vert",
                    "common/composite.frag",
                    &layouts,
                    &formats,
                    composite_blend(compositing),
                ),
                target,
            ),
        )?;
        Ok(Self {
            image,
            set,
            sampler,
            composite,
            name: name.to_owned(),
        })
    }

    /// The accumulation image of `format` and `extent`, and a composite set that samples it.
    fn image_and_set(
        ctx: &Context,
        (format, extent): (TargetFormat, vk::Extent2D),
        sampler: &Sampler,
        name: &str,
    ) -> Result<(RenderTarget, DescriptorSet)> {
        let image = RenderTarget::intermediate(ctx, extent, format)?;
        let set =
            DescriptorSet::with_bindings(ctx, &BINDINGS, STAGES, &format!("{name} composite"))?;
        set.write_image(
            0,
            image.image().view(),
            sampler.raw(),
            vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
        );
        Ok((image, set))
    }

    /// Replaces the image by one of `extent`, with a set of its own: the old image and set
    /// are destroyed once the frames that may use them complete (`vulkan::retire`).
    pub(crate) fn resize(&mut self, ctx: &Context, extent: vk::Extent2D) -> Result<()> {
        let format = self.image.format();
        (self.image, self.set) =
            Self::image_and_set(ctx, (format, extent), &self.sampler, &self.name)?;
        Ok(())
    }

    /// The accumulation image's view, to render into.
    pub(crate) fn view(&self) -> vk::ImageView {
        self.image.image().view()
    }

    pub(crate) fn image(&self) -> vk::Image {
        self.image.image().raw()
    }

    /// Makes the image ready to be cleared and rendered into, after any earlier frame's use.
    ///
    /// # Safety
    /// `cmd` is recording on this image's device, outside a rendering scope.
    pub(crate) unsafe fn cmd_begin(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        let barrier = image_barrier(self.image(), Access::Reused, Access::ColorAttachment);
        // SAFETY: upheld by the caller.
        unsafe { cmd_image_barriers(device, cmd, &[barrier]) };
    }

    /// Makes what was accumulated readable by the composite.
    ///
    /// # Safety
    /// `cmd` is recording on this image's device, outside a rendering scope, after the passes
    /// that accumulated.
    pub(crate) unsafe fn cmd_finish(&self, device: &ash::Device, cmd: vk::CommandBuffer) {
        let barrier = image_barrier(
            self.image(),
            Access::ColorAttachment,
            Access::FragmentSampled,
        );
        // SAFETY: upheld by the caller.
        unsafe { cmd_image_barriers(device, cmd, &[barrier]) };
    }

    /// Draws the composite onto `target`'s region, in a scope begun on it.
    ///
    /// # Safety
    /// `cmd` is recording inside a rendering scope on `target`, after [`Self::cmd_finish`];
    /// `target` matches the description this was made for.
    pub(crate) unsafe fn cmd_draw_composite(
        &self,
        device: &ash::Device,
        cmd: vk::CommandBuffer,
        target: &TargetView,
    ) {
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_set_region(device, cmd, target);
            self.composite.bind(cmd, &[self.set.raw()]);
            device.cmd_draw(cmd, 3, 1, 0, 0);
        }
    }
}

/// Makes the host's earlier colour-attachment writes to `target` visible to this frame's
/// blending (a host that drew its scene just before recording the volume).
///
/// # Safety
/// `cmd` is recording outside a rendering scope; `target.image` is in
/// `COLOR_ATTACHMENT_OPTIMAL`.
pub(crate) unsafe fn cmd_enter_target(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    target: &TargetView,
) {
    let barrier = image_barrier(
        target.image,
        Access::ColorAttachment,
        Access::ColorAttachment,
    );
    // SAFETY: upheld by the caller.
    unsafe { cmd_image_barriers(device, cmd, &[barrier]) };
}

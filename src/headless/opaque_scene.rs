//! The headless host's opaque scene: a scene's `[[opaque]]` quads (docs/MODEL.md §9) drawn
//! the way a host engine draws its own geometry, into the colour target with a depth buffer of
//! its own, before the volume is recorded through the public embedding API with that depth as
//! its input. `dvr render` and the benchmarks use it; an engine has its own.

use ash::vk;
use glam::DMat4;

use crate::error::Result;
use crate::opaque::OpaqueQuad;
use crate::target::{DepthView, TargetView};
use crate::view::DepthDirection;
use crate::vulkan::barrier::{cmd_image_barriers, image_barrier_aspect};
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::pipeline::{DepthDesc, GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering_in, cmd_begin_rendering_resolving_depth, Load};
use crate::vulkan::Role;
use crate::vulkan::{Access, Buffer, BufferDesc, Context, Image, ImageDesc};

/// The quads' one binding: their corners and colours.
const BINDINGS: [(u32, BindingKind); 1] = [(0, BindingKind::StorageBuffer)];
const STAGES: vk::ShaderStageFlags = vk::ShaderStageFlags::VERTEX;

gpu_block! {
    /// The push constants of `shaders/opaque/quad.vert`.
    struct QuadPush {
        clip_from_box: [f32; 16],
    }
}

/// The opaque scene's shaders' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::vulkan::interface::ShaderInterface;
    ["opaque/quad.vert", "opaque/quad.frag"]
        .map(|shader| ShaderInterface::new(shader, STAGES, &BINDINGS).push::<QuadPush>())
        .to_vec()
}

/// The depth format of the headless host.
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

/// Quads, their pipeline and the depth buffer they are drawn with.
pub struct OpaqueScene {
    ctx: Context,
    quads: u32,
    _buffer: Buffer,
    set: DescriptorSet,
    pipeline: Pipeline,
    depth: Image,
    /// For a multisampled target: the depth resolved to one sample (sample 0), which the
    /// volume samples, as a host with multisampled depth resolves it.
    resolved: Option<Image>,
    direction: DepthDirection,
}

impl OpaqueScene {
    /// Uploads `quads` and builds their pipeline for a colour target of `color_format` and a
    /// depth buffer of `extent` (the colour image's), ordered as `direction` says.
    pub fn new(
        ctx: &Context,
        quads: &[OpaqueQuad],
        color_format: vk::Format,
        extent: vk::Extent2D,
        direction: DepthDirection,
    ) -> Result<Self> {
        let target = (color_format, vk::SampleCountFlags::TYPE_1);
        Self::for_target(ctx, quads, target, extent, direction)
    }

    /// [`Self::new`] for a colour target of `samples` per pixel: the quads are drawn with a
    /// depth buffer of as many, resolved (sample 0) into the one-sample depth the volume reads.
    pub fn for_target(
        ctx: &Context,
        quads: &[OpaqueQuad],
        (color_format, samples): (vk::Format, vk::SampleCountFlags),
        extent: vk::Extent2D,
        direction: DepthDirection,
    ) -> Result<Self> {
        // quad.vert's `Quads`: five vec4s a quad, its corners then its colour.
        let vectors: Vec<[f32; 4]> = quads
            .iter()
            .flat_map(|q| {
                let corners = q.corners.map(|c| [c.x, c.y, c.z, 1.0]);
                let [r, g, b] = q.color;
                corners.into_iter().chain([[r, g, b, 1.0]])
            })
            .map(|v| v.map(|c| c as f32))
            .collect();
        let bytes: &[u8] = bytemuck::cast_slice(&vectors);
        let mut buffer = Buffer::new(
            ctx,
            BufferDesc::upload(
                bytes.len().max(16) as u64,
                vk::BufferUsageFlags::STORAGE_BUFFER,
            )
            .role(Role::OpaqueGeometry),
            "opaque quads",
        )?;
        buffer.write(bytes)?;
        let set = DescriptorSet::with_bindings(ctx, &BINDINGS, STAGES, "opaque quads")?;
        set.write_buffer(0, &buffer);
        let size = [extent.width, extent.height];
        let usage = vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT | vk::ImageUsageFlags::SAMPLED;
        let depth = Image::new(
            ctx,
            ImageDesc::new_2d(DEPTH_FORMAT, size)
                .usage(usage)
                .samples(samples),
            "host depth",
        )?;
        let resolved = (samples != vk::SampleCountFlags::TYPE_1)
            .then(|| {
                let desc = ImageDesc::new_2d(DEPTH_FORMAT, size).usage(usage);
                Image::new(ctx, desc, "host depth, resolved")
            })
            .transpose()?;
        let layouts = [set.layout()];
        let formats = [color_format];
        let compare = match direction {
            DepthDirection::Standard => vk::CompareOp::LESS,
            DepthDirection::Reversed => vk::CompareOp::GREATER,
        };
        let pipeline = Pipeline::graphics(
            ctx,
            &GraphicsDesc {
                push_constant_bytes: push_bytes::<QuadPush>(),
                depth: Some(DepthDesc {
                    format: DEPTH_FORMAT,
                    test: true,
                    write: true,
                    compare,
                }),
                samples,
                ..GraphicsDesc::new(
                    "opaque/quad.vert",
                    "opaque/quad.frag",
                    &layouts,
                    &formats,
                    crate::render::blend::replace(),
                )
            },
        )?;
        Ok(Self {
            ctx: ctx.clone(),
            quads: quads.len() as u32,
            _buffer: buffer,
            set,
            pipeline,
            depth,
            resolved,
            direction,
        })
    }

    /// Clears `target`'s region to `background` (alpha 0) and the depth buffer there to far,
    /// draws the quads seen through `clip_from_box` onto the region, and leaves the depth in
    /// `DEPTH_STENCIL_READ_ONLY_OPTIMAL` for the volume to read. Returns the target with its
    /// depth.
    ///
    /// # Safety
    /// `cmd` is recording outside a rendering scope; `target` is in `COLOR_ATTACHMENT_OPTIMAL`
    /// and has the format and extent this scene was made for.
    pub unsafe fn cmd_draw(
        &self,
        cmd: vk::CommandBuffer,
        target: &TargetView,
        background: [f64; 3],
        clip_from_box: DMat4,
    ) -> TargetView {
        let device = self.ctx.device();
        let aspect = vk::ImageAspectFlags::DEPTH;
        let far = match self.direction {
            DepthDirection::Standard => 1.0,
            DepthDirection::Reversed => 0.0,
        };
        let [r, g, b] = background.map(|c| c as f32);
        let push = QuadPush {
            clip_from_box: clip_from_box.as_mat4().to_cols_array(),
        };
        let barrier = |image: &Image, from, to| image_barrier_aspect(image.raw(), aspect, from, to);
        // The depth the volume reads: the quads' own, or its resolve.
        let read = self.resolved.as_ref().unwrap_or(&self.depth);
        // SAFETY: upheld by the caller; the depth images and quads are this scene's own.
        unsafe {
            let reused: Vec<_> = std::iter::once(barrier(
                &self.depth,
                Access::Reused,
                Access::DepthAttachment,
            ))
            .chain(
                self.resolved
                    .iter()
                    .map(|image| barrier(image, Access::Reused, Access::DepthResolve)),
            )
            .collect();
            cmd_image_barriers(device, cmd, &reused);
            let colour = [(target.view, Load::Clear([r, g, b, 0.0]))];
            match &self.resolved {
                None => cmd_begin_rendering_in(
                    device,
                    cmd,
                    target.region(),
                    &colour,
                    Some((self.depth.view(), Some(far))),
                ),
                Some(resolved) => cmd_begin_rendering_resolving_depth(
                    device,
                    cmd,
                    target.region(),
                    &colour,
                    ((self.depth.view(), far), resolved.view()),
                ),
            }
            self.pipeline.bind(cmd, &[self.set.raw()]);
            self.pipeline.push_constants(cmd, &push);
            device.cmd_draw(cmd, 6 * self.quads, 1, 0, 0);
            device.cmd_end_rendering(cmd);
            let written_by = match self.resolved {
                Some(_) => Access::DepthResolve,
                None => Access::DepthAttachment,
            };
            let written = [barrier(read, written_by, Access::DepthSampled)];
            cmd_image_barriers(device, cmd, &written);
        }
        self.view_of(target)
    }

    /// `target` with the depth [`Self::cmd_draw`] drew, for a later draw of the same frame
    /// over what is there (a later pass over another group of bricks).
    pub fn view_of(&self, target: &TargetView) -> TargetView {
        let read = self.resolved.as_ref().unwrap_or(&self.depth);
        TargetView {
            depth: Some(DepthView::read_only(
                read.view(),
                DEPTH_FORMAT,
                read.usage(),
            )),
            ..*target
        }
    }
}

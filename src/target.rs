//! What a renderer draws into: the description a method is built for ([`TargetDesc`]) and
//! each frame's views ([`TargetView`], [`DepthView`]), which methods and hosts share; and the
//! library's own offscreen colour targets in the framebuffer formats a scene may ask for, with
//! readback to a host [`FloatImage`]. Below the renderers, which import it.

use ash::vk;

use crate::error::{Error, Result};
pub use crate::model::TargetFormat;
use crate::output::FloatImage;
use crate::vulkan::staging::{download_rows, RowLayout, DEFAULT_STAGING_BUDGET};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc};

/// One texel of `format` as floats.
fn decode(format: TargetFormat, texel: &[u8]) -> [f32; 4] {
    match format {
        TargetFormat::Rgba8 => std::array::from_fn(|c| f32::from(texel[c]) / 255.0),
        TargetFormat::Rgba16F => std::array::from_fn(|c| {
            half::f16::from_le_bytes([texel[2 * c], texel[2 * c + 1]]).to_f32()
        }),
        TargetFormat::Rgba32F => std::array::from_fn(|c| {
            f32::from_le_bytes([
                texel[4 * c],
                texel[4 * c + 1],
                texel[4 * c + 2],
                texel[4 * c + 3],
            ])
        }),
    }
}

/// An offscreen colour image a renderer draws into.
pub struct RenderTarget {
    image: Image,
    format: TargetFormat,
}

impl RenderTarget {
    /// A `width x height` target; checks that the format can be blended into and that the size
    /// is within the device's framebuffer limits.
    pub fn new(ctx: &Context, width: u32, height: u32, format: TargetFormat) -> Result<Self> {
        Self::with_role(ctx, [width, height], format, Role::Target)
    }

    /// A target a method renders through on its way to the host's (an intermediate).
    pub fn intermediate(ctx: &Context, extent: vk::Extent2D, format: TargetFormat) -> Result<Self> {
        Self::with_role(
            ctx,
            [extent.width, extent.height],
            format,
            Role::IntermediateTarget,
        )
    }

    fn with_role(
        ctx: &Context,
        [width, height]: [u32; 2],
        format: TargetFormat,
        role: Role,
    ) -> Result<Self> {
        let limits = ctx.limits();
        let (max_w, max_h) = (limits.max_framebuffer_width, limits.max_framebuffer_height);
        if width == 0 || height == 0 || width > max_w || height > max_h {
            return Err(Error::DeviceLimit {
                what: format!("a {width}x{height} render target"),
                reason: format!("sizes must lie in 1..={max_w} x 1..={max_h}"),
            });
        }
        let needed = vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND
            | vk::FormatFeatureFlags::SAMPLED_IMAGE
            | vk::FormatFeatureFlags::TRANSFER_SRC;
        if !ctx.format_features(format.vk()).contains(needed) {
            return Err(Error::FormatUnsupported {
                format: format.vk(),
                feature: "blending, sampling and transfer as a render target",
            });
        }
        let desc = ImageDesc::new_2d(format.vk(), [width, height])
            .usage(
                vk::ImageUsageFlags::COLOR_ATTACHMENT
                    | vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            )
            .role(role);
        Ok(Self {
            image: Image::new(ctx, desc, "render target")?,
            format,
        })
    }

    pub fn image(&self) -> &Image {
        &self.image
    }

    pub fn format(&self) -> TargetFormat {
        self.format
    }

    pub fn extent(&self) -> vk::Extent2D {
        let e = self.image.extent();
        vk::Extent2D {
            width: e.width,
            height: e.height,
        }
    }

    /// The description of this target for a renderer: its format and size, one frame in
    /// flight, no depth.
    pub fn desc(&self) -> TargetDesc {
        let extent = self.extent();
        TargetDesc::offscreen(self.format.vk(), extent.width, extent.height)
    }

    /// What a renderer records into.
    pub fn view(&self) -> TargetView {
        TargetView {
            image: self.image.raw(),
            view: self.image.view(),
            format: self.format.vk(),
            extent: self.extent(),
            region: None,
            depth: None,
        }
    }

    /// Copies the target to the host. `from` is the access it was last used with; it is left
    /// in `from`'s layout.
    pub fn read_back(&self, ctx: &Context, from: Access) -> Result<FloatImage> {
        let extent = self.extent();
        let layout = RowLayout::of_image(&self.image, self.format.texel_bytes());
        let mut pixels = Vec::with_capacity((extent.width * extent.height) as usize);
        let texel_bytes = self.format.texel_bytes() as usize;
        let after = if from == Access::Nothing {
            Access::TransferRead
        } else {
            from
        };
        download_rows(
            ctx,
            &self.image,
            layout,
            DEFAULT_STAGING_BUDGET,
            from,
            after,
            |_, rows| {
                pixels.extend(
                    rows.chunks_exact(texel_bytes)
                        .map(|t| decode(self.format, t)),
                );
                Ok(())
            },
        )?;
        Ok(FloatImage {
            width: extent.width,
            height: extent.height,
            pixels,
        })
    }
}

/// What a renderer draws into, described once when it is made, as a host engine describes its
/// frame to Dear ImGui's Vulkan backend (`ImGui_ImplVulkan_InitInfo`) or egui-ash-renderer:
/// every frame's [`TargetView`] must match it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetDesc {
    /// The colour image's format: any the device can blend into (`COLOR_ATTACHMENT_BLEND`),
    /// sRGB and BGRA included. The volume is composited over what the image already holds.
    pub color_format: vk::Format,
    /// The format of the host's depth image, when the volume meets the host's opaque scene
    /// (docs/MODEL.md §9); `None`: no depth input. The image needs `SAMPLED` usage.
    pub depth_format: Option<vk::Format>,
    /// Samples per pixel of the colour image (any count the device's
    /// `framebufferColorSampleCounts` has). With more than one, the passes onto the target
    /// rasterize at that count and shade once per pixel (every covered sample gets the
    /// pixel's colour, the edges of the volume's proxy geometry are antialiased by coverage),
    /// the renderer's own images stay single-sampled, and the host's depth it samples is a
    /// single-sampled one of the same size (the host's depth resolved, docs/EMBEDDING.md).
    pub samples: vk::SampleCountFlags,
    /// The size of the region the volume is drawn in ([`TargetView::region`]; the whole image
    /// by default); a renderer's intermediate images have this size.
    pub extent: vk::Extent2D,
    /// How many frames the host records before waiting for the oldest (its frames in
    /// flight): per-frame uniforms and descriptor sets form a ring of this many.
    pub frames_in_flight: u32,
    /// The host's rendering scope the volume's last pass is recorded in
    /// (`Renderer::cmd_draw_in_scope`); `None`: the renderer begins and ends its own scopes
    /// (`Renderer::cmd_draw`).
    pub host_scope: Option<HostScope>,
}

/// A rendering scope the host begins with the target as its one colour attachment, and its
/// depth (and stencil) attachment in a read-only layout, which dvr's pipelines onto the target
/// must be compatible with: they neither test nor write them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HostScope {
    /// The scope's depth attachment format, `UNDEFINED` for none.
    pub depth_attachment_format: vk::Format,
    /// The scope's stencil attachment format, `UNDEFINED` for none.
    pub stencil_attachment_format: vk::Format,
}

impl TargetDesc {
    /// An offscreen target of `format`, `width x height`, one frame in flight, no depth.
    pub fn offscreen(format: vk::Format, width: u32, height: u32) -> Self {
        Self {
            color_format: format,
            depth_format: None,
            samples: vk::SampleCountFlags::TYPE_1,
            extent: vk::Extent2D { width, height },
            frames_in_flight: 1,
            host_scope: None,
        }
    }

    /// This description with the region's size `extent`, checked against the device.
    pub fn resized(&self, ctx: &Context, extent: vk::Extent2D) -> Result<Self> {
        let desc = Self { extent, ..*self };
        desc.validate(ctx)?;
        Ok(desc)
    }

    /// The depth and stencil attachment formats of the scope the passes onto the target are
    /// drawn in: the host's, or none in dvr's own.
    pub(crate) fn scope_attachments(&self) -> [vk::Format; 2] {
        self.host_scope.map_or([vk::Format::UNDEFINED; 2], |scope| {
            [
                scope.depth_attachment_format,
                scope.stencil_attachment_format,
            ]
        })
    }

    /// The `depth` vector of the uniform blocks: 1 if the host's depth is bound, and one over
    /// the target's size.
    pub(crate) fn depth_uniform(&self) -> [f32; 4] {
        [
            if self.depth_format.is_some() {
                1.0
            } else {
                0.0
            },
            1.0 / self.extent.width as f32,
            1.0 / self.extent.height as f32,
            0.0,
        ]
    }

    /// Checks the description against the device: the colour format blends, the depth format
    /// can be sampled, a sample count the device renders, a size within the framebuffer limits, frames in flight.
    pub fn validate(&self, ctx: &Context) -> Result<()> {
        let limits = ctx.limits();
        let vk::Extent2D { width, height } = self.extent;
        if width == 0
            || height == 0
            || width > limits.max_framebuffer_width
            || height > limits.max_framebuffer_height
        {
            return Err(Error::DeviceLimit {
                what: format!("a {width}x{height} target"),
                reason: format!(
                    "sizes must lie in 1..={} x 1..={}",
                    limits.max_framebuffer_width, limits.max_framebuffer_height
                ),
            });
        }
        if self.samples.as_raw().count_ones() != 1 {
            return Err(Error::invalid(format!(
                "a target's samples per pixel is one count, got {:?}",
                self.samples
            )));
        }
        let counts = limits.framebuffer_color_sample_counts;
        if !counts.contains(self.samples) {
            return Err(Error::DeviceLimit {
                what: format!("a target of {:?} samples per pixel", self.samples),
                reason: format!("the device renders colour with {counts:?}"),
            });
        }
        if !(1..=16).contains(&self.frames_in_flight) {
            return Err(Error::invalid(format!(
                "frames in flight must lie in 1..=16, got {}",
                self.frames_in_flight
            )));
        }
        if !ctx
            .format_features(self.color_format)
            .contains(vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND)
        {
            return Err(Error::FormatUnsupported {
                format: self.color_format,
                feature: "blending as the colour target",
            });
        }
        if let Some(depth) = self.depth_format {
            if !ctx
                .format_features(depth)
                .contains(vk::FormatFeatureFlags::SAMPLED_IMAGE)
            {
                return Err(Error::FormatUnsupported {
                    format: depth,
                    feature: "sampling the host's depth",
                });
            }
        }
        Ok(())
    }
}

/// The host's depth image for one frame: a view of its depth aspect, the colour's extent, in
/// `layout` (`DEPTH_STENCIL_READ_ONLY_OPTIMAL`, or `DEPTH_READ_ONLY_OPTIMAL`,
/// `READ_ONLY_OPTIMAL`, `GENERAL`), its writes made visible to fragment-shader sampled reads,
/// as the host's projection wrote it (reversed-Z and an infinite far plane included).
///
/// Vulkan cannot be asked what an image was created with, so the view declares its format
/// and usage: [`TargetView::check`] refuses, in one line, a depth without `SAMPLED` usage, of
/// another format than the description's, or in a layout the shaders cannot sample (the
/// validation layer does not see all of that on every driver).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DepthView {
    pub view: vk::ImageView,
    pub layout: vk::ImageLayout,
    /// The depth image's format, as created.
    pub format: vk::Format,
    /// The depth image's usage, as created: it must include `SAMPLED`.
    pub usage: vk::ImageUsageFlags,
}

impl DepthView {
    /// A view of a depth image of `format` created with `usage`, in
    /// `DEPTH_STENCIL_READ_ONLY_OPTIMAL` (the layout the renderers expect by default).
    pub fn read_only(view: vk::ImageView, format: vk::Format, usage: vk::ImageUsageFlags) -> Self {
        Self {
            view,
            layout: vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
            format,
            usage,
        }
    }
}

/// The colour image a frame is recorded into, and the host's depth for it. The colour image
/// is in `COLOR_ATTACHMENT_OPTIMAL` on entry and is left so.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TargetView {
    pub image: vk::Image,
    /// A 2-D colour view of its first mip level and layer.
    pub view: vk::ImageView,
    pub format: vk::Format,
    /// The whole image's size.
    pub extent: vk::Extent2D,
    /// The rectangle of the image the volume is drawn in (a split view's pane, an editor's
    /// viewport), of the description's extent; `None`: the whole image. Nothing outside it
    /// is written, and the view's projection maps its clip space onto it.
    pub region: Option<vk::Rect2D>,
    /// The host's depth, of the whole image's size; required when the description has a
    /// depth format.
    pub depth: Option<DepthView>,
}

impl TargetView {
    /// The rectangle the volume is drawn in.
    pub fn region(&self) -> vk::Rect2D {
        self.region.unwrap_or(vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent: self.extent,
        })
    }

    /// The region's offset in the image, as the shaders take it: `[x, y, 0, 0]`.
    pub(crate) fn region_uniform(&self) -> [f32; 4] {
        let offset = self.region().offset;
        [offset.x as f32, offset.y as f32, 0.0, 0.0]
    }

    /// Refuses a target that differs from the description the renderer was made for.
    pub fn check(&self, desc: &TargetDesc) -> Result<()> {
        let region = self.region();
        if self.format != desc.color_format || region.extent != desc.extent {
            return Err(Error::invalid(format!(
                "the target is {:?} with a {}x{} region, the renderer was made for {:?} {}x{}",
                self.format,
                region.extent.width,
                region.extent.height,
                desc.color_format,
                desc.extent.width,
                desc.extent.height
            )));
        }
        let (x, y) = (i64::from(region.offset.x), i64::from(region.offset.y));
        let fits = x >= 0
            && y >= 0
            && x + i64::from(region.extent.width) <= i64::from(self.extent.width)
            && y + i64::from(region.extent.height) <= i64::from(self.extent.height);
        if !fits {
            return Err(Error::invalid(format!(
                "the region {}x{} at ({x}, {y}) does not lie inside the {}x{} image",
                region.extent.width, region.extent.height, self.extent.width, self.extent.height
            )));
        }
        if self.depth.is_some() != desc.depth_format.is_some() {
            return Err(Error::invalid(
                "the target's depth must be given exactly when the description has a depth format",
            ));
        }
        let readable = [
            vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
            vk::ImageLayout::DEPTH_READ_ONLY_OPTIMAL,
            vk::ImageLayout::READ_ONLY_OPTIMAL,
            vk::ImageLayout::GENERAL,
        ];
        let Some(depth) = self.depth else {
            return Ok(());
        };
        if !readable.contains(&depth.layout) {
            return Err(Error::invalid(format!(
                "the host's depth is in {:?}; the renderers sample it in a read-only depth layout ({readable:?})",
                depth.layout
            )));
        }
        if !depth.usage.contains(vk::ImageUsageFlags::SAMPLED) {
            return Err(Error::invalid(format!(
                "the host's depth image has usage {:?} without SAMPLED: the renderers sample it (create it with DEPTH_STENCIL_ATTACHMENT | SAMPLED)",
                depth.usage
            )));
        }
        if Some(depth.format) != desc.depth_format {
            return Err(Error::invalid(format!(
                "the host's depth is {:?}, the renderer was made for {:?}",
                depth.format,
                desc.depth_format.unwrap_or(vk::Format::UNDEFINED)
            )));
        }
        Ok(())
    }
}

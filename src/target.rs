//! Offscreen colour targets in the framebuffer formats a scene may ask for, and readback to a
//! host [`FloatImage`].

use ash::vk;

use crate::error::{Error, Result};
use crate::output::FloatImage;
use crate::render::{TargetDesc, TargetView};
use crate::vulkan::staging::{download_rows, RowLayout, DEFAULT_STAGING_BUDGET};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc};

/// The colour formats a renderer blends into.
/// The default is `Rgba32F`: blending hundreds of slices into half floats loses what each
/// adds (docs/CONVENTIONS.md), and a reference implementation's default image should be exact;
/// `rgba16f` and `rgba8` are the speed trades a scene can ask for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum TargetFormat {
    Rgba8,
    Rgba16F,
    #[default]
    Rgba32F,
}

impl TargetFormat {
    pub const ALL: [Self; 3] = [Self::Rgba8, Self::Rgba16F, Self::Rgba32F];

    pub fn vk(self) -> vk::Format {
        match self {
            Self::Rgba8 => vk::Format::R8G8B8A8_UNORM,
            Self::Rgba16F => vk::Format::R16G16B16A16_SFLOAT,
            Self::Rgba32F => vk::Format::R32G32B32A32_SFLOAT,
        }
    }

    pub fn texel_bytes(self) -> u64 {
        match self {
            Self::Rgba8 => 4,
            Self::Rgba16F => 8,
            Self::Rgba32F => 16,
        }
    }

    /// Half a unit in the last place a blend into this format rounds to, and whether it is
    /// relative to the value (floats) or absolute (rgba8, of 1).
    pub fn half_ulp(self) -> (f64, bool) {
        match self {
            Self::Rgba32F => (2.0f64.powi(-24), true),
            Self::Rgba16F => (2.0f64.powi(-11), true),
            Self::Rgba8 => (0.5 / 255.0, false),
        }
    }

    /// The scene-file name (`rgba8`, `rgba16f`, `rgba32f`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Rgba8 => "rgba8",
            Self::Rgba16F => "rgba16f",
            Self::Rgba32F => "rgba32f",
        }
    }

    fn decode(self, texel: &[u8]) -> [f32; 4] {
        match self {
            Self::Rgba8 => std::array::from_fn(|c| f32::from(texel[c]) / 255.0),
            Self::Rgba16F => std::array::from_fn(|c| {
                half::f16::from_le_bytes([texel[2 * c], texel[2 * c + 1]]).to_f32()
            }),
            Self::Rgba32F => std::array::from_fn(|c| {
                f32::from_le_bytes([
                    texel[4 * c],
                    texel[4 * c + 1],
                    texel[4 * c + 2],
                    texel[4 * c + 3],
                ])
            }),
        }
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
                        .map(|t| self.format.decode(t)),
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

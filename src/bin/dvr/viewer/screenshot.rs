//! Reading a swapchain image back (`--screenshot`, `s`) in `dvr render`'s PNG encoding: the
//! swapchain stores what the renderer wrote (linear values, sRGB-encoded by the hardware on
//! an sRGB format, swizzled on BGRA), so each texel is decoded back to the linear value and
//! encoded as `dvr render` encodes it (8-bit linear RGB, opaque; docs/MODEL.md §8).

use dvr::ash::vk;
use dvr::output::{FloatImage, PngAlpha};
use dvr::vulkan::barrier::cmd_memory_barrier;
use dvr::vulkan::{Access, Buffer, BufferDesc, Context};
use dvr::{Error, Result};

/// A host-visible copy of one swapchain image.
pub struct Readback {
    buffer: Buffer,
    format: vk::Format,
    extent: vk::Extent2D,
}

impl Readback {
    /// A buffer for an image of `format` (one of the swapchain's formats) and `extent`.
    pub fn new(ctx: &Context, format: vk::Format, extent: vk::Extent2D) -> Result<Self> {
        let bytes = u64::from(extent.width) * u64::from(extent.height) * texel_bytes(format)?;
        let buffer = Buffer::new(
            ctx,
            BufferDesc::readback(bytes, vk::BufferUsageFlags::TRANSFER_DST),
            "screenshot",
        )?;
        Ok(Self {
            buffer,
            format,
            extent,
        })
    }

    /// Records the copy of `image`, which is in `TRANSFER_SRC_OPTIMAL`, to the buffer.
    ///
    /// # Safety
    /// `cmd` records outside a rendering scope on the buffer's device; `image` has this
    /// readback's format and extent.
    pub unsafe fn cmd_copy(
        &self,
        device: &dvr::ash::Device,
        cmd: vk::CommandBuffer,
        image: vk::Image,
    ) {
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: self.extent.width,
                height: self.extent.height,
                depth: 1,
            });
        // SAFETY: upheld by the caller.
        unsafe {
            device.cmd_copy_image_to_buffer(
                cmd,
                image,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                self.buffer.raw(),
                &[region],
            );
            cmd_memory_barrier(device, cmd, Access::TransferWrite, Access::HostRead);
        }
    }

    /// The copied image as linear values, once the frame that copied it has completed.
    pub fn image(&self) -> Result<FloatImage> {
        let bytes = self.buffer.mapped()?;
        let pixels = match self.format {
            vk::Format::B8G8R8A8_SRGB | vk::Format::B8G8R8A8_UNORM => bytes
                .chunks_exact(4)
                .map(|t| [t[2], t[1], t[0], t[3]])
                .map(|t| self.decode8(t))
                .collect(),
            vk::Format::R8G8B8A8_SRGB | vk::Format::R8G8B8A8_UNORM => bytes
                .chunks_exact(4)
                .map(|t| self.decode8([t[0], t[1], t[2], t[3]]))
                .collect(),
            vk::Format::A2B10G10R10_UNORM_PACK32 => bytes
                .chunks_exact(4)
                .map(|t| {
                    let v = u32::from_le_bytes([t[0], t[1], t[2], t[3]]);
                    let channel = |shift: u32| ((v >> shift) & 0x3ff) as f32 / 1023.0;
                    [channel(0), channel(10), channel(20), (v >> 30) as f32 / 3.0]
                })
                .collect(),
            vk::Format::R16G16B16A16_SFLOAT => bytes
                .chunks_exact(8)
                .map(|t| {
                    let channel =
                        |i: usize| half::f16::from_le_bytes([t[2 * i], t[2 * i + 1]]).to_f32();
                    [channel(0), channel(1), channel(2), channel(3)]
                })
                .collect(),
            other => return Err(unsupported(other)),
        };
        Ok(FloatImage {
            width: self.extent.width,
            height: self.extent.height,
            pixels,
        })
    }

    /// The PNG `dvr render` would write of the copied image.
    pub fn png(&self) -> Result<Vec<u8>> {
        self.image()?
            .encode_png(PngAlpha::Opaque)
            .map_err(Error::invalid)
    }

    fn decode8(&self, [r, g, b, a]: [u8; 4]) -> [f32; 4] {
        let srgb = matches!(
            self.format,
            vk::Format::B8G8R8A8_SRGB | vk::Format::R8G8B8A8_SRGB
        );
        let colour = |c: u8| {
            let v = f32::from(c) / 255.0;
            if srgb {
                srgb_to_linear(v)
            } else {
                v
            }
        };
        [colour(r), colour(g), colour(b), f32::from(a) / 255.0]
    }
}

/// The sRGB transfer function's inverse (IEC 61966-2-1), as the hardware decodes.
fn srgb_to_linear(v: f32) -> f32 {
    if v <= 0.04045 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

fn texel_bytes(format: vk::Format) -> Result<u64> {
    match format {
        vk::Format::B8G8R8A8_SRGB
        | vk::Format::B8G8R8A8_UNORM
        | vk::Format::R8G8B8A8_SRGB
        | vk::Format::R8G8B8A8_UNORM
        | vk::Format::A2B10G10R10_UNORM_PACK32 => Ok(4),
        vk::Format::R16G16B16A16_SFLOAT => Ok(8),
        other => Err(unsupported(other)),
    }
}

fn unsupported(format: vk::Format) -> Error {
    Error::invalid(format!(
        "screenshots of a {format:?} swapchain are not supported"
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Decoding inverts the hardware's encoding to well within the 8-bit output's step.
    #[test]
    fn srgb_decoding_inverts_the_encoding() {
        for i in 0..=255u8 {
            let linear = f32::from(i) / 255.0;
            let encoded = if linear <= 0.0031308 {
                linear * 12.92
            } else {
                1.055 * linear.powf(1.0 / 2.4) - 0.055
            };
            assert!((srgb_to_linear(encoded) - linear).abs() < 1e-5);
        }
    }
}

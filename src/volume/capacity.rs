//! What the device can hold: a 3D image's dimension limit, its format's support and its
//! memory, checked before anything is allocated (for the single image and the brick pool).

use ash::vk;

use super::encoding::TexelEncoding;
use crate::error::{Error, Result};
use crate::vulkan::Context;

/// Bytes of a `dims` image of `encoding`'s texels.
pub(super) fn volume_bytes(dims: [u32; 3], encoding: &TexelEncoding) -> u64 {
    dims.iter().map(|&d| u64::from(d)).product::<u64>() * encoding.bytes
}

/// The dimension limit, the format's support (sampled, linear filter, transfer) and the memory
/// of the device, checked before anything is allocated.
pub fn check_device_can_hold(
    ctx: &Context,
    dims: [u32; 3],
    encoding: &TexelEncoding,
) -> Result<()> {
    let what = || format!("a {}x{}x{} volume", dims[0], dims[1], dims[2]);
    let max = ctx.limits().max_image_dimension3_d;
    if dims.iter().any(|&d| d > max) {
        return Err(Error::DeviceLimit {
            what: what(),
            reason: format!(
                "maxImageDimension3D is {max} (volume.bricks = true keeps it as bricks)"
            ),
        });
    }
    let features = ctx.format_features(encoding.format);
    let needed = [
        (vk::FormatFeatureFlags::SAMPLED_IMAGE, "sampling"),
        (
            vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR,
            "linear filtering",
        ),
        (vk::FormatFeatureFlags::TRANSFER_DST, "transfer"),
    ];
    if let Some((_, feature)) = needed.iter().find(|(flag, _)| !features.contains(*flag)) {
        return Err(Error::FormatUnsupported {
            format: encoding.format,
            feature,
        });
    }
    let bytes = volume_bytes(dims, encoding);
    // SAFETY: valid physical device; the query has no other preconditions.
    let properties = unsafe {
        ctx.instance().get_physical_device_image_format_properties(
            ctx.physical_device(),
            encoding.format,
            vk::ImageType::TYPE_3D,
            vk::ImageTiling::OPTIMAL,
            vk::ImageUsageFlags::SAMPLED
                | vk::ImageUsageFlags::TRANSFER_DST
                | vk::ImageUsageFlags::TRANSFER_SRC,
            vk::ImageCreateFlags::empty(),
        )
    }
    .map_err(|result| Error::DeviceLimit {
        what: what(),
        reason: format!("the format's image properties are unavailable ({result})"),
    })?;
    if bytes > properties.max_resource_size {
        return Err(Error::DeviceLimit {
            what: what(),
            reason: format!(
                "it needs {} MiB, the largest 3D image is {} MiB",
                bytes >> 20,
                properties.max_resource_size >> 20
            ),
        });
    }
    let memory = ctx.device_local_bytes();
    if bytes > memory {
        return Err(Error::DeviceLimit {
            what: what(),
            reason: format!(
                "it needs {} MiB, the device has {} MiB",
                bytes >> 20,
                memory >> 20
            ),
        });
    }
    Ok(())
}

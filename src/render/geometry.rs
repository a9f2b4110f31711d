//! The facts of a volume and transfer table that every renderer's uniforms need.

use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;

/// What renderers' uniforms need to know of the volume and the transfer table.
#[derive(Clone, Copy, Debug)]
pub(crate) struct RenderGeometry {
    pub(crate) dims: [u32; 3],
    pub(crate) spacing: [f64; 3],
    pub(crate) half_extent: glam::DVec3,
    pub(crate) scalar_mapping: [f32; 2],
    pub(crate) table_size: u32,
    pub(crate) opacity_unit: f64,
}

impl RenderGeometry {
    pub(crate) fn new(volume: &VolumeTexture, transfer: &TransferTexture) -> Self {
        Self {
            dims: volume.dims(),
            spacing: volume.spacing(),
            half_extent: volume.half_extent(),
            scalar_mapping: volume.scalar_mapping(),
            table_size: transfer.size(),
            opacity_unit: transfer.opacity_unit(),
        }
    }
}

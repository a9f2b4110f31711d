//! The facts of a volume and transfer table that every renderer's uniforms need.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;

/// What renderers' uniforms need to know of the volume and the transfer table.
#[derive(Clone, Debug)]
pub(crate) struct RenderGeometry {
    pub(crate) dims: [u32; 3],
    pub(crate) spacing: [f64; 3],
    pub(crate) half_extent: glam::DVec3,
    pub(crate) scalar_mapping: [f32; 2],
    pub(crate) table_size: u32,
    opacity_unit: Arc<AtomicU64>,
    transparent: Arc<AtomicBool>,
}

impl RenderGeometry {
    /// The transfer table's opacity unit now (it follows `TransferTexture::update`).
    pub(crate) fn opacity_unit(&self) -> f64 {
        f64::from_bits(self.opacity_unit.load(Ordering::Relaxed))
    }

    /// Whether the transfer table's opacity is 0 everywhere now: nothing to draw.
    pub(crate) fn transparent(&self) -> bool {
        self.transparent.load(Ordering::Relaxed)
    }

    pub(crate) fn new(volume: &VolumeTexture, transfer: &TransferTexture) -> Self {
        Self {
            dims: volume.dims(),
            spacing: volume.spacing(),
            half_extent: volume.half_extent(),
            scalar_mapping: volume.scalar_mapping(),
            table_size: transfer.size(),
            opacity_unit: transfer.shared_opacity_unit(),
            transparent: transfer.shared_transparency(),
        }
    }
}

//! `dvr render`'s flags, which `dvr demo`, `dvr bench` and `dvr sweep` take too: the scene
//! keys they override, and the outputs beside the image.

use std::path::PathBuf;

use clap::Args;
use dvr::scene::Overrides;

/// Flags that override the scene's keys of the same name.
#[derive(Args)]
pub struct RenderFlags {
    /// Also write a 32-bit float EXR (linear, unclamped, alpha = 1 - T).
    #[arg(long)]
    pub exr: Option<PathBuf>,
    /// Add the coverage 1 - T as the PNG's alpha, for compositing (the colour still holds the
    /// background: render over black for premultiplied colour).
    #[arg(long)]
    pub png_alpha: bool,
    /// Rendering method: slice3d | slice2d | halfangle | raycast | raycast-multipass |
    /// reference.
    #[arg(long)]
    pub method: Option<String>,
    /// under | over | mip | minip | xray.
    #[arg(long)]
    pub compositing: Option<String>,
    /// Sampling distance in box units.
    #[arg(long, allow_negative_numbers = true)]
    pub step: Option<f64>,
    /// Number of slices across the volume (instead of --step).
    #[arg(long)]
    pub slices: Option<u32>,
    /// rgba8 | rgba16f | rgba32f.
    #[arg(long)]
    pub framebuffer: Option<String>,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Opacity at which ray casters stop a ray (1 turns it off; by default what it drops
    /// stays within 1/510: 0.998 for colours up to 1).
    #[arg(long)]
    pub early_termination: Option<f64>,
    /// Skip bricks that are empty under the transfer function: true | false.
    #[arg(long)]
    pub empty_space_skipping: Option<bool>,
    /// Jitter ray starts (seeded by render.jitter_seed): true | false.
    #[arg(long)]
    pub jitter: Option<bool>,
    /// post | pre | preintegrated (transfer.classification).
    #[arg(long)]
    pub classification: Option<String>,
    /// Turn the camera by this many degrees about its up vector through its target.
    #[arg(long, allow_negative_numbers = true)]
    pub azimuth: Option<f64>,
    /// slice2d: correct opacity for the ray's length between slices: true | false.
    #[arg(long)]
    pub slice2d_correction: Option<bool>,
    /// The error accepted on every channel of 99.9 % of the pixels (render.tolerance): the
    /// step, early termination, skipping and framebuffer not given are chosen to keep it.
    #[arg(long)]
    pub tolerance: Option<f64>,
    /// Keep the volume as bricks: auto (where an axis exceeds the device's largest 3D image)
    /// | true | false (volume.bricks).
    #[arg(long)]
    pub bricks: Option<String>,
    /// Voxels a brick owns per side: a power of two from 8 to 256 (volume.brick_size).
    #[arg(long)]
    pub brick_size: Option<u32>,
    /// Level of detail: auto | a level (0 the volume, each next halving every axis;
    /// render.lod).
    #[arg(long)]
    pub lod: Option<String>,
    /// With --lod auto, the most pixels a voxel of the level a sample reads may cover
    /// (render.lod_scale).
    #[arg(long)]
    pub lod_scale: Option<f64>,
    /// Also write what was rendered and chosen (method, settings, a tolerance's choice, GPU
    /// time) as JSON.
    #[arg(long)]
    pub report: Option<PathBuf>,
}

impl RenderFlags {
    pub fn overrides(&self) -> Overrides {
        Overrides {
            method: self.method.clone(),
            compositing: self.compositing.clone(),
            step: self.step,
            slices: self.slices,
            framebuffer: self.framebuffer.clone(),
            width: self.width,
            height: self.height,
            early_termination: self.early_termination,
            empty_space_skipping: self.empty_space_skipping,
            jitter: self.jitter,
            classification: self.classification.clone(),
            azimuth: self.azimuth,
            slice2d_correction: self.slice2d_correction,
            tolerance: self.tolerance,
            bricks: self.bricks.clone(),
            brick_size: self.brick_size,
            lod: self.lod.clone(),
            lod_scale: self.lod_scale,
        }
    }
}

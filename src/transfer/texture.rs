//! The transfer function as a 1D lookup texture, rebuilt without touching the volume.
//!
//! Entry `i` holds the function at `s = i / (N - 1)`: colour in RGB and, in A, the optical
//! depth of one opacity unit `-ln(1 - a)` computed in f64. Storing the optical depth rather
//! than `a` keeps tiny opacities exact through opacity correction on the GPU, where
//! `1 - (1 - a)^k` in fp32 would cancel; `a = 1` is stored as a huge finite depth so filtering
//! never mixes an infinity. Shaders look up `u = (s (N - 1) + 0.5) / N` so that entries sit
//! at texel centres.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};

use ash::vk;

use super::table_build::{self, TableBuild};
use super::{Span, TransferFunction};
use crate::error::{Error, Result};
use crate::vulkan::staging::{read_back_sampled, upload_rows, RowLayout, StagingRing};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler, SharedTexture};

/// Default number of table entries (where the device's 1D images are that long: see
/// [`table_size_for`]). A kink of the piecewise-linear function inside a cell is off by at most
/// its slope change times a quarter cell, so 16384 entries keep a kink of slope change 30
/// (opacity 0 to 0.3 over 1 % of the range) within 4.6e-4.
pub const DEFAULT_TABLE_SIZE: u32 = 16384;

/// The default table size on `ctx`'s device: [`DEFAULT_TABLE_SIZE`], or its longest 1D image.
pub fn table_size_for(ctx: &Context) -> u32 {
    DEFAULT_TABLE_SIZE.min(ctx.limits().max_image_dimension1_d)
}

/// The optical depth stored for `a = 1`: opaque after any distance a renderer steps.
const OPAQUE_DEPTH_F32: f32 = 1.0e30;
/// The same for half-float tables (their largest finite value is 65504).
const OPAQUE_DEPTH_F16: f32 = 6.0e4;

/// The transfer-function lookup texture.
pub struct TransferTexture {
    // Shared with the renderers that sample them, as the volume's are.
    image: Arc<Image>,
    sampler: Arc<Sampler>,
    size: u32,
    // The opacity unit the table's optical depths refer to, as f64 bits, shared with the
    // renderers made with this table so that an update reaches their next frame.
    opacity_unit: Arc<AtomicU64>,
    // How many times the contents were replaced, shared with the renderers that derive a
    // table from this one on their own (the ray caster's step table).
    generation: Arc<AtomicU64>,
    // Whether every opacity in the table is 0, shared as the opacity unit is: a renderer then
    // has nothing to draw.
    transparent: Arc<AtomicBool>,
    // The pass that builds the table on the GPU for `cmd_update`, made with the first staging
    // ring (a host's init), so that no update pays for a pipeline.
    build: OnceLock<TableBuild>,
}

impl TransferTexture {
    /// A table of `size` entries (at least 2) holding `tf`. RGBA32F where it can be linearly
    /// filtered, else RGBA16F.
    pub fn new(ctx: &Context, tf: &TransferFunction, size: u32) -> Result<Self> {
        let needed = vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR
            | vk::FormatFeatureFlags::TRANSFER_DST;
        let format = [
            vk::Format::R32G32B32A32_SFLOAT,
            vk::Format::R16G16B16A16_SFLOAT,
        ]
        .into_iter()
        .find(|&f| ctx.format_features(f).contains(needed))
        .ok_or(Error::FormatUnsupported {
            format: vk::Format::R16G16B16A16_SFLOAT,
            feature: "linear filtering of a transfer table",
        })?;
        Self::with_format(ctx, tf, size, format)
    }

    /// [`Self::new`] stored as `format`: `R32G32B32A32_SFLOAT`, or `R16G16B16A16_SFLOAT` (half
    /// the memory, optical depths to 2^-11 relative), where the device filters it linearly.
    pub fn with_format(
        ctx: &Context,
        tf: &TransferFunction,
        size: u32,
        format: vk::Format,
    ) -> Result<Self> {
        if size < 2 || size > ctx.limits().max_image_dimension1_d {
            return Err(Error::invalid(format!(
                "transfer table size {size} must lie in [2, {}]",
                ctx.limits().max_image_dimension1_d
            )));
        }
        let needed = vk::FormatFeatureFlags::SAMPLED_IMAGE_FILTER_LINEAR
            | vk::FormatFeatureFlags::TRANSFER_DST;
        let formats = [
            vk::Format::R32G32B32A32_SFLOAT,
            vk::Format::R16G16B16A16_SFLOAT,
        ];
        if !formats.contains(&format) || !ctx.format_features(format).contains(needed) {
            return Err(Error::FormatUnsupported {
                format,
                feature: "linear filtering of a transfer table",
            });
        }
        let desc = ImageDesc::new_1d(format, size)
            .usage(
                vk::ImageUsageFlags::SAMPLED
                    | vk::ImageUsageFlags::TRANSFER_DST
                    | vk::ImageUsageFlags::TRANSFER_SRC,
            )
            .role(Role::TransferTable);
        let mut texture = Self {
            image: Arc::new(Image::new(ctx, desc, "transfer function")?),
            sampler: Arc::new(Sampler::linear_clamp(ctx, "transfer sampler")?),
            size,
            opacity_unit: Arc::new(AtomicU64::new(tf.opacity_unit().to_bits())),
            generation: Arc::new(AtomicU64::new(0)),
            transparent: Arc::new(AtomicBool::new(is_transparent(tf))),
            build: OnceLock::new(),
        };
        texture.write(ctx, tf, Access::Nothing)?;
        Ok(texture)
    }

    /// Replaces the table's contents with `tf`, submitting to the context's queue and waiting
    /// (the headless path; a host records [`Self::cmd_update`] into its frame instead). Sound
    /// while every frame that reads the table was submitted to that same queue: the upload's
    /// barrier orders the copy after their reads.
    pub fn update(&mut self, ctx: &Context, tf: &TransferFunction) -> Result<()> {
        self.write(ctx, tf, Access::ShaderSampled)?;
        self.replaced(tf);
        Ok(())
    }

    /// Publishes a replacement by `tf` to the renderers made with this table.
    fn replaced(&self, tf: &TransferFunction) {
        self.opacity_unit
            .store(tf.opacity_unit().to_bits(), Ordering::Relaxed);
        self.transparent
            .store(is_transparent(tf), Ordering::Relaxed);
        self.generation.fetch_add(1, Ordering::Relaxed);
    }

    /// Staging for [`Self::cmd_update`]: a slot per frame in flight, of the table's size and
    /// room for the function's pieces. The first ring also makes the pass that builds the
    /// table on the GPU.
    pub fn staging_ring(&self, ctx: &Context, frames_in_flight: u32) -> Result<StagingRing> {
        if self.build.get().is_none() {
            let _ = self.build.set(TableBuild::new(ctx, frames_in_flight)?);
        }
        let bytes = table_build::slot_bytes(self.table_bytes_len());
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        StagingRing::with_usage(ctx, bytes, frames_in_flight, (usage, "transfer table"))
    }

    /// Records the replacement of the table's contents by `tf` into `cmd`, a host's frame,
    /// through slot `frame_index` of `staging` (from [`Self::staging_ring`]): the copy waits
    /// for earlier frames' reads of the table, and later reads (this frame's renderers) wait
    /// for the copy. Renderers made with this table use `tf`'s opacity unit from their next
    /// `prepare` on: update, then prepare, then draw.
    ///
    /// The CPU writes the function's pieces into the slot (a few bytes per control point) and
    /// a compute pass builds the entries from them (docs/MODEL.md §2, "Updating the table");
    /// with a ring from elsewhere, or more control points than the slot has room for, the CPU
    /// builds the entries itself.
    ///
    /// # Safety
    /// `cmd` is recording outside a rendering scope on the
    /// queue the table's readers use, the frame that last used the slot has completed, and the
    /// table and `staging` outlive the commands.
    pub unsafe fn cmd_update(
        &mut self,
        cmd: vk::CommandBuffer,
        staging: &mut StagingRing,
        frame_index: usize,
        tf: &TransferFunction,
    ) -> Result<()> {
        let (size, format) = (self.size, self.image.format());
        let table_bytes = self.table_bytes_len() as usize;
        let slot = staging.slot_mut(frame_index)?;
        let pieces = match self.build.get() {
            Some(_) if slot.usage().contains(vk::BufferUsageFlags::STORAGE_BUFFER) => {
                TableBuild::write_pieces(slot.mapped_mut()?, tf, size, table_bytes)
            }
            _ => None,
        };
        // SAFETY: forwarded from the caller.
        unsafe {
            match (pieces, self.build.get_mut()) {
                (Some(pieces), Some(build)) => {
                    let half = format != vk::Format::R32G32B32A32_SFLOAT;
                    let opaque = opaque_depth(format);
                    let shape = (size, pieces, table_bytes);
                    build.cmd_build(cmd, (frame_index, slot), shape, (half, opaque))?;
                    staging.cmd_copy(cmd, frame_index, &self.image)?;
                }
                _ => staging.cmd_upload(cmd, frame_index, &self.image, |slot| {
                    write_entries(tf, size, format, slot)
                })?,
            }
        }
        self.replaced(tf);
        Ok(())
    }

    fn texel_bytes(&self) -> u64 {
        texel_bytes(self.image.format())
    }

    fn table_bytes_len(&self) -> u64 {
        u64::from(self.size) * self.texel_bytes()
    }

    fn write(&mut self, ctx: &Context, tf: &TransferFunction, from: Access) -> Result<()> {
        let (size, format) = (self.size, self.image.format());
        let layout = RowLayout::of_image(&self.image, self.texel_bytes());
        upload_rows(
            ctx,
            &self.image,
            layout,
            layout.total_bytes(),
            from,
            Access::ShaderSampled,
            |_, staging| write_entries(tf, size, format, staging),
        )
    }

    /// The table's entries `[r, g, b, -ln(1 - a)]` as the GPU holds them (for tests and
    /// checks), submitting to the context's queue and waiting.
    pub fn read_back(&self, ctx: &Context) -> Result<Vec<[f32; 4]>> {
        let bytes = read_back_sampled(ctx, &self.image, self.texel_bytes(), u64::MAX)?;
        let entries = if self.image.format() == vk::Format::R32G32B32A32_SFLOAT {
            bytemuck::pod_collect_to_vec(&bytes)
        } else {
            let halves: Vec<[half::f16; 4]> = bytemuck::pod_collect_to_vec(&bytes);
            halves.iter().map(|h| h.map(half::f16::to_f32)).collect()
        };
        Ok(entries)
    }

    pub fn image(&self) -> &Image {
        &self.image
    }

    pub fn sampler(&self) -> &Sampler {
        &self.sampler
    }

    /// The image and sampler, shared: what a renderer holds so that it never samples a
    /// destroyed table.
    pub(crate) fn share(&self) -> SharedTexture {
        SharedTexture {
            _image: Arc::clone(&self.image),
            _sampler: Arc::clone(&self.sampler),
        }
    }

    /// Number of entries.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// The opacity unit the stored optical depths refer to.
    pub fn opacity_unit(&self) -> f64 {
        f64::from_bits(self.opacity_unit.load(Ordering::Relaxed))
    }

    /// The opacity unit as renderers follow it across updates.
    /// The count of replacements (uploads) of the table's contents, as a shared counter.
    pub(crate) fn shared_generation(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.generation)
    }

    pub(crate) fn shared_opacity_unit(&self) -> Arc<AtomicU64> {
        Arc::clone(&self.opacity_unit)
    }

    /// Whether every opacity of the table is 0, as renderers follow it across updates.
    pub(crate) fn shared_transparency(&self) -> Arc<AtomicBool> {
        Arc::clone(&self.transparent)
    }
}

/// Whether `tf` has no opacity anywhere: piecewise linear, its largest is at a point.
fn is_transparent(tf: &TransferFunction) -> bool {
    tf.points().iter().all(|p| p.rgba[3] == 0.0)
}

/// The table's entries `[r, g, b, -ln(1 - a)]` at `s = i / (size - 1)`.
pub fn table_entries(tf: &TransferFunction, size: u32, format: vk::Format) -> Vec<[f32; 4]> {
    let mut entries = Vec::with_capacity(size as usize);
    for_each_entry(tf, size, format, |_, texel| entries.push(texel));
    entries
}

/// Calls `emit(i, [r, g, b, -ln(1 - a)])` for every entry in order, `s = i / (size - 1)`: the
/// function walked segment by segment (no search per entry, products rather than quotients),
/// and the optical depth taken once per run of equal opacities (a constant segment, a
/// transparent range). An update's CPU cost is this loop: it agrees with
/// [`TransferFunction::evaluate`] and [`super::optical_depth_per_unit`] in f64 to a few units in the
/// last place, far below the f32 (or f16) the table stores.
fn for_each_entry(
    tf: &TransferFunction,
    size: u32,
    format: vk::Format,
    mut emit: impl FnMut(usize, [f32; 4]),
) {
    let opaque = opaque_depth(format);
    let step = 1.0 / f64::from(size - 1);
    let mut previous = (f64::NAN, 0.0f32);
    let mut texel = |[r, g, b, a]: [f64; 4]| {
        let depth = if a == previous.0 {
            previous.1
        } else {
            let depth = depth_of(a);
            let depth = if depth.is_finite() {
                (depth as f32).min(opaque)
            } else {
                opaque
            };
            previous = (a, depth);
            depth
        };
        [r as f32, g as f32, b as f32, depth]
    };
    tf.for_each_span(size, |entries, span| match span {
        Span::Constant(rgba) => entries.for_each(|i| emit(i, texel(rgba))),
        Span::Linear(p0, p1) => {
            let inverse_width = 1.0 / (p1.x - p0.x);
            let delta: [f64; 4] = std::array::from_fn(|c| p1.rgba[c] - p0.rgba[c]);
            for i in entries {
                let w = (f64::from(i as u32) * step - p0.x) * inverse_width;
                emit(i, texel(std::array::from_fn(|c| p0.rgba[c] + delta[c] * w)));
            }
        }
    });
}

/// `-ln(1 - a)` ([`super::optical_depth_per_unit`]) at a logarithm's cost (`ln_1p` costs two): its
/// series where `a` is small, the first term left out below `a^5`, and elsewhere the logarithm
/// of `1 - a`, which keeps all but `1e-16 / a` of `a` (relative error at most 1.1e-12, where
/// the table stores 6e-8).
fn depth_of(a: f64) -> f64 {
    if a.abs() < 1e-4 {
        a * (1.0 + a * (0.5 + a * (1.0 / 3.0 + a * 0.25)))
    } else {
        -(1.0 - a).ln()
    }
}

/// The optical depth a table of `format` stores for `a = 1`.
fn opaque_depth(format: vk::Format) -> f32 {
    if format == vk::Format::R32G32B32A32_SFLOAT {
        OPAQUE_DEPTH_F32
    } else {
        OPAQUE_DEPTH_F16
    }
}

/// Bytes per texel of a table stored as `format` (RGBA32F, else RGBA16F).
fn texel_bytes(format: vk::Format) -> u64 {
    if format == vk::Format::R32G32B32A32_SFLOAT {
        16
    } else {
        8
    }
}

/// Writes the table's texels for `tf` into `out` as an image of `format` stores them (RGBA32F,
/// else RGBA16F), with no allocation: what an update puts straight into its staging slot.
fn write_entries(
    tf: &TransferFunction,
    size: u32,
    format: vk::Format,
    out: &mut [u8],
) -> Result<()> {
    let f32_texels = format == vk::Format::R32G32B32A32_SFLOAT;
    let texel = texel_bytes(format) as usize;
    let out = out
        .get_mut(..size as usize * texel)
        .ok_or_else(|| Error::invalid("the staging slot is smaller than the table"))?;
    for_each_entry(tf, size, format, |i, entry| {
        let at = &mut out[i * texel..(i + 1) * texel];
        if f32_texels {
            at.copy_from_slice(bytemuck::bytes_of(&entry));
        } else {
            // Colours past the largest half float are held there (the GPU build does too).
            let halves = entry.map(|c| half::f16::from_f32(c.min(65504.0)));
            at.copy_from_slice(bytemuck::bytes_of(&halves));
        }
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::transfer::optical_depth_per_unit;

    /// The entries as `evaluate` gives them one by one, searching the points each time.
    fn searched(tf: &TransferFunction, size: u32, opaque: f32) -> Vec<[f32; 4]> {
        (0..size)
            .map(|i| {
                let [r, g, b, a] = tf.evaluate(f64::from(i) / f64::from(size - 1));
                let depth = optical_depth_per_unit(a);
                let depth = if depth.is_finite() {
                    (depth as f32).min(opaque)
                } else {
                    opaque
                };
                [r as f32, g as f32, b as f32, depth]
            })
            .collect()
    }

    #[test]
    fn the_walk_along_the_points_gives_what_evaluate_gives() {
        let functions = [
            vec![[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.2]],
            // Points inside the range, a step (two points at one x), a = 1, flat runs.
            vec![
                [0.1, 0.2, 0.2, 0.2, 0.0],
                [0.3, 1.0, 0.0, 0.0, 0.0],
                [0.3, 0.0, 1.0, 0.0, 0.7],
                [0.5, 0.0, 0.0, 1.0, 1.0],
                [0.5 + 1.0 / 16383.0, 1.0, 1.0, 1.0, 0.25],
                [0.9, 1.0, 1.0, 1.0, 0.25],
            ],
        ];
        for rows in functions {
            let tf = TransferFunction::from_rows(&rows, 1.0 / 256.0).expect("tf");
            for (format, opaque) in [
                (vk::Format::R32G32B32A32_SFLOAT, OPAQUE_DEPTH_F32),
                (vk::Format::R16G16B16A16_SFLOAT, OPAQUE_DEPTH_F16),
            ] {
                for size in [2, 7, 16384] {
                    let walked = table_entries(&tf, size, format);
                    let expected = searched(&tf, size, opaque);
                    // Within an f32 unit in the last place (relative), or 1e-12 near zero.
                    let close = |x: f32, y: f32| (x - y).abs() <= 1.2e-7 * y.abs().max(1e-5);
                    let same = walked
                        .iter()
                        .zip(&expected)
                        .all(|(a, b)| (0..4).all(|c| close(a[c], b[c])));
                    assert!(same && walked.len() == expected.len(), "{rows:?} at {size}");
                }
                let size = 64;
                let mut bytes = vec![0u8; size * 16];
                write_entries(&tf, size as u32, format, &mut bytes).expect("fits");
                let texel = if format == vk::Format::R32G32B32A32_SFLOAT {
                    16
                } else {
                    8
                };
                assert!(
                    bytes[size * texel..].iter().all(|&b| b == 0),
                    "nothing past the table"
                );
                assert!(write_entries(&tf, size as u32, format, &mut bytes[..8]).is_err());
            }
        }
        for a in [0.0, 1e-12, 9.9e-5, 1e-4, 0.3, 0.999_999, 1.0] {
            let exact = optical_depth_per_unit(a);
            let ours = depth_of(a);
            assert!(
                // Far below an f32's 6e-8: `1 - a` keeps all but 1e-16 / a of `a`.
                (ours - exact).abs() <= 1e-11 * exact.abs() || ours == exact,
                "{a}: {ours} against {exact}"
            );
        }
    }
}

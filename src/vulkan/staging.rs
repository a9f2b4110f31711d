//! Moving image contents through host-visible staging buffers in slabs, so an image of any
//! size moves with a staging buffer no larger than a fixed budget.
//!
//! An image is seen as `slices * rows_per_slice` rows of `row_bytes` each (x fastest, then y,
//! then z). A slab is a run of whole rows; it becomes at most three copy regions (the rest of a
//! slice, whole slices, the start of a slice), since a copy region must be a box.

use ash::vk;

use super::barrier::cmd_image_barrier;
use super::image::COLOR_LAYERS;
use super::{Access, Buffer, BufferDesc, Context, Image};
use crate::error::{Error, Result};

/// Default staging budget: 64 MiB.
pub const DEFAULT_STAGING_BUDGET: u64 = 64 << 20;

/// How an image's texels are laid out as rows.
#[derive(Clone, Copy, Debug)]
pub struct RowLayout {
    pub row_bytes: u64,
    pub rows_per_slice: u32,
    pub slices: u32,
}

impl RowLayout {
    /// The layout of a whole image whose texels are `texel_bytes` wide.
    pub fn of_image(image: &Image, texel_bytes: u64) -> Self {
        let extent = image.extent();
        Self {
            row_bytes: u64::from(extent.width) * texel_bytes,
            rows_per_slice: extent.height,
            slices: extent.depth,
        }
    }

    pub fn total_rows(&self) -> u64 {
        u64::from(self.rows_per_slice) * u64::from(self.slices)
    }

    pub fn total_bytes(&self) -> u64 {
        self.total_rows() * self.row_bytes
    }

    /// Rows per slab under `budget` bytes (at least one).
    fn rows_per_slab(&self, budget: u64) -> u64 {
        (budget / self.row_bytes.max(1)).clamp(1, self.total_rows().max(1))
    }

    /// Copy regions for rows `[first, first + count)`, buffer offsets from 0.
    fn regions(&self, width: u32, first: u64, count: u64) -> Vec<vk::BufferImageCopy> {
        let ny = u64::from(self.rows_per_slice);
        let mut regions = Vec::with_capacity(3);
        let mut row = first;
        let end = first + count;
        while row < end {
            let (z, y) = (row / ny, row % ny);
            let (extent_y, extent_z) = if y == 0 && end - row >= ny {
                (ny, (end - row) / ny)
            } else {
                ((ny - y).min(end - row), 1)
            };
            regions.push(
                vk::BufferImageCopy::default()
                    .buffer_offset((row - first) * self.row_bytes)
                    .image_subresource(COLOR_LAYERS)
                    .image_offset(vk::Offset3D {
                        x: 0,
                        y: y as i32,
                        z: z as i32,
                    })
                    .image_extent(vk::Extent3D {
                        width,
                        height: extent_y as u32,
                        depth: extent_z as u32,
                    }),
            );
            row += extent_y * extent_z;
        }
        regions
    }
}

/// Fills `image` from the host: `fill(first_row, bytes)` writes the rows starting at
/// `first_row` into `bytes` (a whole number of rows). The image goes from `from` to `to`.
pub fn upload_rows(
    ctx: &Context,
    image: &Image,
    layout: RowLayout,
    budget: u64,
    from: Access,
    to: Access,
    mut fill: impl FnMut(u64, &mut [u8]) -> Result<()>,
) -> Result<()> {
    let rows_per_slab = layout.rows_per_slab(budget);
    let mut staging = Buffer::new(
        ctx,
        BufferDesc::upload(
            rows_per_slab * layout.row_bytes,
            vk::BufferUsageFlags::TRANSFER_SRC,
        ),
        "staging upload",
    )?;
    let total = layout.total_rows();
    let width = image.extent().width;
    let mut first = 0;
    while first < total {
        let count = rows_per_slab.min(total - first);
        let bytes = (count * layout.row_bytes) as usize;
        let mapped = staging.mapped_mut()?;
        fill(first, &mut mapped[..bytes])?;
        let regions = layout.regions(width, first, count);
        let (is_first, is_last) = (first == 0, first + count == total);
        ctx.submit_and_wait(|cmd| {
            let before = if is_first {
                from
            } else {
                Access::TransferWrite
            };
            // SAFETY: `cmd` is recording; the image is in `before`'s layout.
            unsafe {
                cmd_image_barrier(
                    ctx.device(),
                    cmd,
                    image.raw(),
                    (before, Access::TransferWrite),
                );
                ctx.device().cmd_copy_buffer_to_image(
                    cmd,
                    staging.raw(),
                    image.raw(),
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &regions,
                );
                if is_last {
                    cmd_image_barrier(ctx.device(), cmd, image.raw(), (Access::TransferWrite, to));
                }
            }
            Ok(())
        })?;
        first += count;
    }
    Ok(())
}

/// Reads `image` back to the host: `consume(first_row, bytes)` receives whole rows in order.
/// The image goes from `from` to `to`.
pub fn download_rows(
    ctx: &Context,
    image: &Image,
    layout: RowLayout,
    budget: u64,
    from: Access,
    to: Access,
    mut consume: impl FnMut(u64, &[u8]) -> Result<()>,
) -> Result<()> {
    let rows_per_slab = layout.rows_per_slab(budget);
    let staging = Buffer::new(
        ctx,
        BufferDesc::readback(
            rows_per_slab * layout.row_bytes,
            vk::BufferUsageFlags::TRANSFER_DST,
        ),
        "staging readback",
    )?;
    let total = layout.total_rows();
    if total == 0 {
        return Err(Error::invalid("empty image"));
    }
    let width = image.extent().width;
    let mut first = 0;
    while first < total {
        let count = rows_per_slab.min(total - first);
        let regions = layout.regions(width, first, count);
        let (is_first, is_last) = (first == 0, first + count == total);
        ctx.submit_and_wait(|cmd| {
            let before = if is_first { from } else { Access::TransferRead };
            // SAFETY: `cmd` is recording; the image is in `before`'s layout.
            unsafe {
                cmd_image_barrier(
                    ctx.device(),
                    cmd,
                    image.raw(),
                    (before, Access::TransferRead),
                );
                ctx.device().cmd_copy_image_to_buffer(
                    cmd,
                    image.raw(),
                    vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                    staging.raw(),
                    &regions,
                );
                super::barrier::cmd_memory_barrier(
                    ctx.device(),
                    cmd,
                    Access::TransferWrite,
                    Access::HostRead,
                );
                if is_last {
                    cmd_image_barrier(ctx.device(), cmd, image.raw(), (Access::TransferRead, to));
                }
            }
            Ok(())
        })?;
        let bytes = (count * layout.row_bytes) as usize;
        consume(first, &staging.mapped()?[..bytes])?;
        first += count;
    }
    Ok(())
}

/// The bytes of a sampled image (in [`Access::ShaderSampled`], and left so), `texel_bytes` a
/// texel, read back through slabs of at most `budget` bytes: for tests and checks.
pub fn read_back_sampled(
    ctx: &Context,
    image: &Image,
    texel_bytes: u64,
    budget: u64,
) -> Result<Vec<u8>> {
    let layout = RowLayout::of_image(image, texel_bytes);
    let mut bytes = Vec::with_capacity(layout.total_bytes() as usize);
    download_rows(
        ctx,
        image,
        layout,
        budget,
        Access::ShaderSampled,
        Access::ShaderSampled,
        |_, rows| {
            bytes.extend_from_slice(rows);
            Ok(())
        },
    )?;
    Ok(bytes)
}

/// Host-visible staging for uploads recorded into a host's frames: one slot per frame in
/// flight, so an upload never overwrites what a pending frame's copy still reads.
pub struct StagingRing {
    ctx: Context,
    slots: Vec<Buffer>,
}

impl StagingRing {
    /// `frames_in_flight` slots of `slot_bytes` each.
    pub fn new(ctx: &Context, slot_bytes: u64, frames_in_flight: u32, name: &str) -> Result<Self> {
        Self::with_usage(
            ctx,
            slot_bytes,
            frames_in_flight,
            (vk::BufferUsageFlags::empty(), name),
        )
    }

    /// [`Self::new`] with slots usable as `usage` too (a compute pass that writes what the copy
    /// reads).
    pub(crate) fn with_usage(
        ctx: &Context,
        slot_bytes: u64,
        frames_in_flight: u32,
        (usage, name): (vk::BufferUsageFlags, &str),
    ) -> Result<Self> {
        let usage = usage | vk::BufferUsageFlags::TRANSFER_SRC;
        let slots = (0..frames_in_flight.max(1))
            .map(|frame| {
                Buffer::new(
                    ctx,
                    BufferDesc::upload(slot_bytes, usage),
                    &format!("{name} staging, frame {frame}"),
                )
            })
            .collect::<Result<_>>()?;
        Ok(Self {
            ctx: ctx.clone(),
            slots,
        })
    }

    /// Fills slot `frame` with `fill` (given the slot's mapped bytes) and records its copy into
    /// the whole of `image`, tightly packed: the copy waits for earlier reads of the image as
    /// [`Access::ShaderSampled`], and leaves it so for later ones.
    ///
    /// The ring and the image are destroyed no earlier than frame slot `frame` completes
    /// (`retire`).
    ///
    /// # Safety
    /// `cmd` is recording on the ring's device outside a rendering scope, on the queue the
    /// image's readers use; the frame that last used slot `frame` has completed.
    pub(crate) unsafe fn cmd_upload(
        &mut self,
        cmd: vk::CommandBuffer,
        frame: usize,
        image: &Image,
        fill: impl FnOnce(&mut [u8]) -> Result<()>,
    ) -> Result<()> {
        fill(self.slot_mut(frame)?.mapped_mut()?)?;
        // SAFETY: forwarded from the caller.
        unsafe { self.cmd_copy(cmd, frame, image) }
    }

    /// Slot `frame`, for the CPU to fill.
    pub(crate) fn slot_mut(&mut self, frame: usize) -> Result<&mut Buffer> {
        let slots = self.slots.len();
        self.slots.get_mut(frame).ok_or_else(|| {
            Error::invalid(format!(
                "frame index {frame} is not below the staging ring's {slots} slots"
            ))
        })
    }

    /// Records the copy of slot `frame` (filled, and its writes by the GPU made visible to
    /// transfer reads) into the whole of `image`, as [`Self::cmd_upload`] does after filling it.
    ///
    /// # Safety
    /// As [`Self::cmd_upload`].
    pub(crate) unsafe fn cmd_copy(
        &mut self,
        cmd: vk::CommandBuffer,
        frame: usize,
        image: &Image,
    ) -> Result<()> {
        let slot = self.slot_mut(frame)?.raw();
        self.ctx.frame_recorded(cmd, frame);
        let device = self.ctx.device();
        let raw = image.raw();
        let region = vk::BufferImageCopy::default()
            .image_subresource(COLOR_LAYERS)
            .image_extent(image.extent());
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_image_barrier(
                device,
                cmd,
                raw,
                (Access::ShaderSampled, Access::TransferWrite),
            );
            device.cmd_copy_buffer_to_image(
                cmd,
                slot,
                raw,
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &[region],
            );
            cmd_image_barrier(
                device,
                cmd,
                raw,
                (Access::TransferWrite, Access::ShaderSampled),
            );
        }
        Ok(())
    }
}

/// Clears the whole of colour image `image` to zero and leaves it in `ShaderSampled`,
/// submitting and waiting: for an image sampled before anything is written into it.
pub fn clear_to_sampled(ctx: &Context, image: &Image) -> Result<()> {
    ctx.submit_and_wait(|cmd| {
        let device = ctx.device();
        // SAFETY: `cmd` is recording; the image outlives the wait.
        unsafe {
            cmd_image_barrier(
                device,
                cmd,
                image.raw(),
                (Access::Nothing, Access::TransferWrite),
            );
            device.cmd_clear_color_image(
                cmd,
                image.raw(),
                vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                &vk::ClearColorValue::default(),
                &[super::image::COLOR_RANGE],
            );
            cmd_image_barrier(
                device,
                cmd,
                image.raw(),
                (Access::TransferWrite, Access::ShaderSampled),
            );
        }
        Ok(())
    })
}

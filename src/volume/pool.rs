//! A bricked volume on the GPU (docs/MODEL.md, "Bricks and levels"): a pool, one 3D image of
//! slots each holding one stored brick (its owned voxels and the halo, in the volume's texel
//! encoding), and a page table per level, a 3D `R32G32B32A32_SINT` image with one entry per
//! brick: where its voxels lie in the pool (the pool texel of voxel 0, so that a sample's
//! position in the pool is its voxel position plus the entry), and 1 if it is resident.
//! Shaders find a sample's voxels through `shaders/common/bricks.glsl`'s `pool_coordinate`,
//! which gives the texture coordinate in the pool where the single 3D image would have been
//! sampled: the same texels, at the same fractional position, so filtering weighs them alike.
//!
//! The pool holds level 0: every brick in a slot of its own, or, for a volume larger than the
//! memory budget's pool, the group of bricks last loaded (a frame is then drawn in passes,
//! `headless::scene_renderer`). A volume uploaded with bricks
//! ([`super::texture::UploadOptions::bricks`]) is a `VolumeTexture` whose image is the pool:
//! renderers bind it where they bind a single image, and the page table and pool uniforms
//! beside it (`render::bindings`).

use std::sync::{Arc, Mutex};

use ash::vk;

use super::bricks::{
    brick_ranges, cell_ranges, pool_slots, BrickLayout, BrickSize, LevelGrid, HALO, SKIP_CELL,
};
use super::capacity::check_device_can_hold;
use super::encoding::{flip_sign_bits, TexelEncoding};
use super::{Volume, VoxelData};
use crate::error::{Error, Result};
use crate::vulkan::interface::gpu_block;
use crate::vulkan::staging::{clear_to_sampled, upload_rows, RowLayout, DEFAULT_STAGING_BUDGET};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler, SharedTexture};

gpu_block! {
    /// The uniform block `BrickPool` of `shaders/common/bricks.glsl` (std140, 80 bytes).
    pub(crate) struct PoolUniforms {
        /// The level's voxels per axis, then 0.
        pub(crate) dims: [u32; 4],
        /// Its bricks per axis, then 0.
        pub(crate) bricks: [u32; 4],
        /// Voxels a brick owns per side, voxels a stored brick has, the halo, and the log2 of
        /// the first (a voxel's brick is a shift).
        pub(crate) brick: [u32; 4],
        /// Slots per axis of the pool, then 0.
        pub(crate) slots: [u32; 4],
        /// One pool texel in its texture coordinates (1 / the pool's texels per axis), then 0.
        pub(crate) texel: [f32; 4],
    }
}

/// The page table's format: a brick's pool offset (xyz) and whether it is resident (w).
const PAGE_FORMAT: vk::Format = vk::Format::R32G32B32A32_SINT;
/// Bytes of one page-table entry.
pub const PAGE_ENTRY_BYTES: u64 = 16;

/// The page-table entry of `brick` held in slot `slot` (x fastest in a pool of `slots`): the
/// pool texel of the level's voxel 0 as the slot places it, and 1 (resident). A brick not
/// resident has the entry 0.
fn page_entry(brick: [u32; 3], slot: u64, slots: [u32; 3], size: BrickSize) -> [i32; 4] {
    let [sx, sy, _] = slots.map(u64::from);
    let index = [slot % sx, slot / sx % sy, slot / (sx * sy)];
    let offset: [i32; 3] = std::array::from_fn(|axis| {
        let corner = index[axis] as i64 * i64::from(size.stored());
        let origin = i64::from(brick[axis] * size.voxels()) - i64::from(HALO);
        (corner - origin) as i32
    });
    [offset[0], offset[1], offset[2], 1]
}

/// A volume's level-0 bricks in a pool of slots, and its page table: every brick resident
/// ([`Self::upload`]), or a pool of fewer slots whose bricks are replaced group by group
/// ([`Self::with_capacity`], [`Self::load`]) for a volume larger than the pool.
pub struct BrickPool {
    pool: Arc<Image>,
    page_table: Arc<Image>,
    sampler: Arc<Sampler>,
    table_sampler: Arc<Sampler>,
    layout: BrickLayout,
    slots: [u32; 3],
    encoding: TexelEncoding,
    /// The volume's dims and voxel type, which [`Self::load`] takes its bricks from.
    source: ([u32; 3], &'static str),
    /// The bricks in the pool, in slot order (brick indices, x fastest).
    resident: Vec<u64>,
    ranges: Vec<[f32; 2]>,
    /// The skipping cells' ranges ([`SKIP_CELL`]).
    cells: Vec<[f32; 2]>,
    /// The same, [`ABSENT`] in the cells of bricks not resident, rewritten by each load:
    /// shared with the skipping grids of the renderers that sample the pool.
    resident_cells: Arc<Mutex<Vec<[f32; 2]>>>,
}

/// A skipping cell's range that says it holds nothing to sample (its brick is elsewhere):
/// no scalar has a minimum above its maximum (`shaders/skipping/visibility.comp`).
pub const ABSENT: [f32; 2] = [f32::INFINITY, f32::NEG_INFINITY];

impl BrickPool {
    /// Cuts `volume` into bricks of `size` and uploads every brick of level 0, each to a
    /// slot of its own (the pool is as large as the volume with its halos).
    pub fn upload(ctx: &Context, volume: &Volume, size: BrickSize) -> Result<Self> {
        let count = BrickLayout::new(volume.dims(), size).levels()[0].count();
        let mut pool = Self::with_capacity(ctx, volume, size, count)?;
        let every: Vec<u64> = (0..count).collect();
        pool.load(ctx, volume, &every)?;
        Ok(pool)
    }

    /// A pool of `capacity` slots (at most the volume's bricks) for `volume` cut into bricks
    /// of `size`, none of them resident yet: the bricks' and skipping cells' ranges are
    /// computed, the pool holds zeros and the page table says every brick is elsewhere.
    pub fn with_capacity(
        ctx: &Context,
        volume: &Volume,
        size: BrickSize,
        capacity: u64,
    ) -> Result<Self> {
        let layout = BrickLayout::new(volume.dims(), size);
        let grid = layout.levels()[0];
        let encoding = TexelEncoding::of_volume(volume);
        let slots = slot_grid(ctx, capacity.clamp(1, grid.count()), size)?;
        let pool_dims = slots.map(|n| n * size.stored());
        check_device_can_hold(ctx, pool_dims, &encoding)?;
        let usage = vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST;
        let pool = Image::new(
            ctx,
            ImageDesc::new_3d(encoding.format, pool_dims)
                .usage(usage)
                .role(Role::BrickPool),
            "brick pool",
        )?;
        clear_to_sampled(ctx, &pool)?;
        let page_table = Image::new(
            ctx,
            ImageDesc::new_3d(PAGE_FORMAT, grid.bricks)
                .usage(usage)
                .role(Role::PageTable),
            "page table, level 0",
        )?;
        let pool = Self {
            pool: Arc::new(pool),
            page_table: Arc::new(page_table),
            sampler: Arc::new(Sampler::linear_clamp(ctx, "brick pool sampler")?),
            table_sampler: Arc::new(Sampler::nearest_clamp(ctx, "page table sampler")?),
            ranges: brick_ranges(volume, &grid, size),
            resident_cells: Arc::new(Mutex::new(Vec::new())),
            cells: cell_ranges(volume, SKIP_CELL),
            layout,
            slots,
            encoding,
            source: (volume.dims(), volume.data().type_name()),
            resident: Vec::new(),
        };
        pool.write_page_table(ctx)?;
        Ok(pool)
    }

    /// Replaces the pool's bricks by `bricks` (level-0 brick indices, x fastest; at most
    /// [`Self::capacity`] of them) of `volume`, the volume the pool was made for, and
    /// rewrites the page table: those bricks resident, every other elsewhere. Submits and
    /// waits; no frame that samples the pool may be in flight.
    pub fn load(&mut self, ctx: &Context, volume: &Volume, bricks: &[u64]) -> Result<()> {
        let grid = self.layout.levels()[0];
        if (volume.dims(), volume.data().type_name()) != self.source
            || TexelEncoding::of_volume(volume) != self.encoding
        {
            return Err(Error::invalid(
                "a brick pool loads bricks of the volume it was made for only",
            ));
        }
        if bricks.len() as u64 > self.capacity() || bricks.iter().any(|&b| b >= grid.count()) {
            return Err(Error::invalid(format!(
                "{} bricks do not fit a pool of {} slots for {} bricks",
                bricks.len(),
                self.capacity(),
                grid.count()
            )));
        }
        let size = self.layout.size();
        let texel = self.encoding.bytes as usize;
        let mut contents = gather(volume, (&grid, size), self.slots, texel, bricks);
        if let VoxelData::I16(_) = volume.data() {
            flip_sign_bits(&mut contents);
        }
        self.encoding.encode_f32(&mut contents);
        upload_image(ctx, &self.pool, self.encoding.bytes, &contents)?;
        self.resident = bricks.to_vec();
        self.write_resident_cells();
        self.write_page_table(ctx)
    }

    /// The skipping cells' ranges for the resident bricks ([`ABSENT`] where none of the
    /// bricks the cell's samples may fall in is resident). A cell covers its voxels' texture
    /// coordinates, `[8 i, 8 i + 8) / n`, whose samples lie at voxel-centre positions
    /// `[8 i - 1/2, 8 i + 15/2)` and so in the bricks of voxels `8 i - 1` to `8 i + 7`.
    fn write_resident_cells(&self) {
        let grid = self.layout.levels()[0];
        let size = self.layout.size().voxels();
        let cells = grid.dims.map(|n| n.div_ceil(SKIP_CELL));
        let mut resident = vec![false; grid.count() as usize];
        for &brick in &self.resident {
            resident[brick as usize] = true;
        }
        // Per axis, the bricks a cell's samples may fall in.
        let bricks_of = |cell: u32, axis: usize| {
            let first = (cell * SKIP_CELL)
                .saturating_sub(1)
                .min(grid.dims[axis] - 1);
            let last = (cell * SKIP_CELL + SKIP_CELL - 1).min(grid.dims[axis] - 1);
            first / size..=last / size
        };
        let ranges = self.cells.iter().enumerate().map(|(index, &range)| {
            let index = index as u32;
            let cell = [
                index % cells[0],
                index / cells[0] % cells[1],
                index / (cells[0] * cells[1]),
            ];
            let any = bricks_of(cell[2], 2).any(|k| {
                bricks_of(cell[1], 1).any(|j| {
                    bricks_of(cell[0], 0).any(|i| resident[grid.index([i, j, k]) as usize])
                })
            });
            if any {
                range
            } else {
                ABSENT
            }
        });
        let mut shared = self
            .resident_cells
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        *shared = ranges.collect();
    }

    /// Writes the page table for the resident bricks.
    fn write_page_table(&self, ctx: &Context) -> Result<()> {
        let grid = self.layout.levels()[0];
        let size = self.layout.size();
        let mut entries = vec![[0i32; 4]; grid.count() as usize];
        for (slot, &brick) in self.resident.iter().enumerate() {
            let entry = page_entry(grid.brick_at(brick), slot as u64, self.slots, size);
            entries[brick as usize] = entry;
        }
        upload_image(
            ctx,
            &self.page_table,
            PAGE_ENTRY_BYTES,
            bytemuck::cast_slice(&entries),
        )
    }

    /// The slots the pool has.
    pub fn capacity(&self) -> u64 {
        self.slots
            .iter()
            .map(|&n| u64::from(n))
            .product::<u64>()
            .min(self.layout.levels()[0].count())
    }

    /// The bricks in the pool, in slot order.
    pub fn resident(&self) -> &[u64] {
        &self.resident
    }

    /// Whether every brick of level 0 is in the pool.
    pub fn holds_every_brick(&self) -> bool {
        self.resident.len() as u64 == self.layout.levels()[0].count()
    }

    /// The pool image (in `ShaderSampled`) and its linear, clamping sampler.
    pub fn pool(&self) -> (&Image, &Sampler) {
        (&self.pool, &self.sampler)
    }

    /// The pool image and its sampler, shared: what the volume texture holds as its image.
    pub(super) fn shared_pool(&self) -> (Arc<Image>, Arc<Sampler>) {
        (Arc::clone(&self.pool), Arc::clone(&self.sampler))
    }

    /// The page table and its sampler, shared: what a renderer holds while it samples them.
    pub(crate) fn share_page_table(&self) -> SharedTexture {
        SharedTexture {
            _image: Arc::clone(&self.page_table),
            _sampler: Arc::clone(&self.table_sampler),
        }
    }

    /// Bytes of device memory the pool and the page table take.
    pub fn gpu_bytes(&self) -> u64 {
        let bytes = |image: &Image, texel: u64| {
            let e = image.extent();
            [e.width, e.height, e.depth]
                .map(u64::from)
                .iter()
                .product::<u64>()
                * texel
        };
        bytes(&self.pool, self.encoding.bytes) + bytes(&self.page_table, PAGE_ENTRY_BYTES)
    }

    /// Level 0's page table (in `ShaderSampled`) and a nearest sampler for `texelFetch`.
    pub fn page_table(&self) -> (&Image, &Sampler) {
        (&self.page_table, &self.table_sampler)
    }

    pub fn layout(&self) -> &BrickLayout {
        &self.layout
    }

    /// Each brick's range of the normalised scalar over what its samples read.
    pub fn ranges(&self) -> &[[f32; 2]] {
        &self.ranges
    }

    /// The cells empty-space skipping goes by ([`SKIP_CELL`] voxels a side) and each one's
    /// range of the normalised scalar over its voxels and a one-voxel apron, x fastest.
    pub fn skip_cells(&self) -> (u32, &[[f32; 2]]) {
        (SKIP_CELL, &self.cells)
    }

    /// [`Self::skip_cells`]' ranges with [`ABSENT`] in the cells of bricks not resident, as
    /// the last load left them, shared: a skipping grid reads them when the pool changes.
    pub(crate) fn resident_cells(&self) -> Arc<Mutex<Vec<[f32; 2]>>> {
        Arc::clone(&self.resident_cells)
    }

    /// What `shaders/common/bricks.glsl` needs to find a brick's slot.
    pub(crate) fn uniforms(&self) -> PoolUniforms {
        let grid = self.layout.levels()[0];
        let size = self.layout.size();
        let pad = |[x, y, z]: [u32; 3]| [x, y, z, 0];
        let texel = self.slots.map(|n| 1.0 / (n * size.stored()) as f32);
        PoolUniforms {
            dims: pad(grid.dims),
            bricks: pad(grid.bricks),
            brick: [size.voxels(), size.stored(), HALO, size.voxels().ilog2()],
            slots: pad(self.slots),
            texel: [texel[0], texel[1], texel[2], 0.0],
        }
    }
}

/// Slots per axis for `count` stored bricks within the device's largest 3D image.
fn slot_grid(ctx: &Context, count: u64, size: BrickSize) -> Result<[u32; 3]> {
    let max = ctx.limits().max_image_dimension3_d;
    pool_slots(count, size, max).ok_or_else(|| Error::DeviceLimit {
        what: format!("{count} bricks of {} voxels", size.stored()),
        reason: format!(
            "a pool holds at most {} of them in a 3D image (maxImageDimension3D {max})",
            u64::from((max / size.stored()).max(1)).pow(3)
        ),
    })
}

/// The pool's texels: brick `bricks[s]` in slot `s` (the other slots zero), each stored voxel
/// the volume's voxel it stands for, clamped to the volume's edge, as little-endian bytes of
/// the voxel type.
fn gather(
    volume: &Volume,
    (grid, size): (&LevelGrid, BrickSize),
    slots: [u32; 3],
    texel: usize,
    bricks: &[u64],
) -> Vec<u8> {
    let stored = size.stored() as usize;
    let pool_dims = slots.map(|n| n as usize * stored);
    let [nx, ny, _] = grid.dims.map(|n| n as usize);
    let source = volume.data().as_bytes();
    let mut contents = vec![0u8; pool_dims.iter().product::<usize>() * texel];
    for (slot, &brick) in bricks.iter().enumerate() {
        let [i, j, k] = grid.brick_at(brick);
        let base = [
            slot % slots[0] as usize,
            slot / slots[0] as usize % slots[1] as usize,
            slot / (slots[0] * slots[1]) as usize,
        ]
        .map(|s| s * stored);
        let origin = [i, j, k].map(|b| i64::from(b * size.voxels()) - i64::from(HALO));
        for z in 0..stored {
            for y in 0..stored {
                for x in 0..stored {
                    let voxel: [usize; 3] = std::array::from_fn(|axis| {
                        let at = origin[axis] + [x, y, z][axis] as i64;
                        at.clamp(0, i64::from(grid.dims[axis]) - 1) as usize
                    });
                    let from = ((voxel[2] * ny + voxel[1]) * nx + voxel[0]) * texel;
                    let to =
                        (((base[2] + z) * pool_dims[1] + base[1] + y) * pool_dims[0] + base[0] + x)
                            * texel;
                    contents[to..to + texel].copy_from_slice(&source[from..from + texel]);
                }
            }
        }
    }
    contents
}

/// Uploads `contents`, tightly packed texels of `texel_bytes`, into the whole of `image`.
fn upload_image(ctx: &Context, image: &Image, texel_bytes: u64, contents: &[u8]) -> Result<()> {
    let layout = RowLayout::of_image(image, texel_bytes);
    upload_rows(
        ctx,
        image,
        layout,
        DEFAULT_STAGING_BUDGET,
        Access::Nothing,
        Access::ShaderSampled,
        |first_row, staging| {
            let start = (first_row * layout.row_bytes) as usize;
            let chunk = contents
                .get(start..start + staging.len())
                .ok_or_else(|| Error::invalid("brick pool contents shorter than the image"))?;
            staging.copy_from_slice(chunk);
            Ok(())
        },
    )
}

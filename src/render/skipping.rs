//! Empty-space skipping: a min-max grid over bricks of the volume (with a one-voxel apron, so
//! trilinear samples on brick borders are covered), computed on upload, and a per-brick
//! "visible under this transfer function" flag, recomputed on the GPU whenever the transfer
//! function changes. A brick is empty when the function's largest opacity over the brick's
//! scalar range is zero. Each brick then holds its Chebyshev distance `d`, in bricks, to the
//! nearest brick of the other kind (docs/MODEL.md, "Where we chose"), [`VISIBLE`] set for
//! a visible one: a ray crosses the cube of `2d - 1` bricks of one kind around it on one look
//! at the grid, jumping it when empty, sampling through it when visible.

use std::cell::RefCell;
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::error::Result;
use crate::transfer::texture::TransferTexture;
use crate::volume::pool::BrickPool;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::cmd_memory_barrier;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::pipeline::Pipeline;
use crate::vulkan::Role;
use crate::vulkan::{Access, Buffer, BufferDesc, Context, Image, Sampler};

/// `(x, y)` group counts covering `invocations` in groups of 64 within the device's limit.
fn groups_for(ctx: &Context, invocations: u64) -> (u32, u32) {
    let groups = invocations.div_ceil(64).max(1);
    let max_x = u64::from(ctx.limits().max_compute_work_group_count[0].max(1));
    let x = groups.min(max_x);
    (x as u32, groups.div_ceil(x).min(u64::from(u32::MAX)) as u32)
}

/// Set in a visible brick's distance (distance.comp, march.glsl).
pub const VISIBLE: u32 = 1 << 16;

/// Voxels per brick edge.
pub const DEFAULT_BRICK_SIZE: u32 = 4;
/// Scalar bins of the transfer function's opacity summary.
const BINS: u64 = 256;
/// Bricks along z per invocation of minmax.comp's `layers` (its constant `RUN`).
const MINMAX_RUN: u32 = 16;

/// The bindings of minmax.comp (the volume) and visibility.comp (the transfer table): the
/// texture, then three storage buffers.
const SAMPLED_AND_BUFFERS: [BindingKind; 4] = [
    BindingKind::Sampled,
    BindingKind::StorageBuffer,
    BindingKind::StorageBuffer,
    BindingKind::StorageBuffer,
];
/// The bindings of distance.comp: source, destination, packed distances, queues.
const DISTANCE_BINDINGS: [BindingKind; 4] = [BindingKind::StorageBuffer; 4];

gpu_block! {
    /// The push constants of `shaders/skipping/minmax.comp`.
    struct MinMaxPush {
        /// xyz: the brick grid.
        bricks: [u32; 4],
    }
}

gpu_block! {
    /// The push constants of `shaders/skipping/visibility.comp`.
    struct VisibilityPush {
        /// xy: the scalar mapping `[t0, k]`.
        mapping: [f32; 4],
        /// Bricks.
        count: u32,
        /// The push range stays 32 bytes, as it always was.
        _pad: [u32; 3],
    }
}

gpu_block! {
    /// The push constants of `shaders/skipping/distance.comp`.
    struct DistancePush {
        /// xyz: the brick grid; w: the axis of this pass.
        grid: [u32; 4],
    }
}

/// The skipping passes' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    use crate::vulkan::interface::ShaderInterface;
    vec![
        ShaderInterface::compute("skipping/minmax.comp#", &SAMPLED_AND_BUFFERS)
            .push::<MinMaxPush>(),
        ShaderInterface::compute("skipping/visibility.comp#", &SAMPLED_AND_BUFFERS)
            .push::<VisibilityPush>(),
        ShaderInterface::compute("skipping/distance.comp#", &DISTANCE_BINDINGS)
            .push::<DistancePush>(),
    ]
}

/// The brick grid of one volume.
pub struct BrickGrid {
    ctx: Context,
    grid: [u32; 3],
    brick_size: u32,
    scalar_mapping: [f32; 2],
    minmax: RefCell<Buffer>,
    bins: Buffer,
    flags: Buffer,
    /// The bricks pass's pairs (distance to a visible brick, to an empty one) and the distance
    /// passes' ping-pong between them; before that, the min-max passes' first and last
    /// columns of each brick (minmax.comp).
    pairs: [Buffer; 2],
    /// The queues of the distance passes along y and z (distance.comp).
    queue: Buffer,
    set: DescriptorSet,
    /// Distance passes from one pair buffer to the other (and to the packed flags).
    distance_sets: [DescriptorSet; 2],
    nearest_pipeline: Pipeline,
    distance_pipeline: Pipeline,
    combine_pipeline: Pipeline,
    bins_pipeline: Pipeline,
    bricks_pipeline: Pipeline,
    /// The min-max passes over a single image; `None` for a bricked volume, whose cells'
    /// ranges the pool gives.
    minmax_pass: Option<MinMaxPass>,
    /// A bricked volume's cells' ranges for the bricks in its pool (`BrickPool::load`),
    /// written into the min-max grid whenever the volume changes.
    resident_cells: Option<Arc<Mutex<Vec<[f32; 2]>>>>,
}

/// The min-max passes over a volume's image (minmax.comp): their set, the `layers` and
/// `apron` pipelines, and their push constants.
struct MinMaxPass {
    set: DescriptorSet,
    layers: Pipeline,
    apron: Pipeline,
    push: MinMaxPush,
}

/// The grid's buffers, for `count` bricks (their roles: [`BrickGrid`]'s fields).
struct GridBuffers {
    minmax: Buffer,
    bins: Buffer,
    flags: Buffer,
    pairs: [Buffer; 2],
    queue: Buffer,
}

impl GridBuffers {
    /// The buffers; the min-max grid in host-visible memory where it is `written` from the
    /// host (a bricked volume's ranges), on the device where minmax.comp computes it.
    fn new(ctx: &Context, count: u64, written: bool) -> Result<Self> {
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let device_buffer = |size: u64, name: &str| {
            let location = gpu_allocator::MemoryLocation::GpuOnly;
            Buffer::new(
                ctx,
                BufferDesc {
                    size,
                    // Copied out by `min_max`.
                    usage: storage | vk::BufferUsageFlags::TRANSFER_SRC,
                    location,
                    role: Role::BrickGrid,
                },
                name,
            )
        };
        let minmax = match written {
            true => Buffer::new(
                ctx,
                BufferDesc::upload(count * 8, storage | vk::BufferUsageFlags::TRANSFER_SRC)
                    .role(Role::BrickGrid),
                "brick min-max",
            )?,
            false => device_buffer(count * 8, "brick min-max")?,
        };
        let bins = device_buffer(BINS * 4, "opacity bins")?;
        let flags = Buffer::new(
            ctx,
            BufferDesc::readback(count * 4, storage).role(Role::BrickGrid),
            "brick distances",
        )?;
        let pairs = [
            device_buffer(count * 8, "brick distance pairs")?,
            device_buffer(count * 8, "brick distance pairs (other)")?,
        ];
        let queue = device_buffer(count * 4, "brick distance queues")?;
        Ok(Self {
            minmax,
            bins,
            flags,
            pairs,
            queue,
        })
    }
}

/// The distance passes' sets: from one pair buffer to the other, and back.
fn distance_sets(ctx: &Context, buffers: &GridBuffers) -> Result<[DescriptorSet; 2]> {
    let distance_set = |from: &Buffer, to: &Buffer| -> Result<DescriptorSet> {
        let set = DescriptorSet::new(
            ctx,
            &DISTANCE_BINDINGS,
            vk::ShaderStageFlags::COMPUTE,
            "brick distance pass",
        )?;
        set.write_buffer(0, from);
        set.write_buffer(1, to);
        set.write_buffer(2, &buffers.flags);
        set.write_buffer(3, &buffers.queue);
        Ok(set)
    };
    let pairs = &buffers.pairs;
    Ok([
        distance_set(&pairs[0], &pairs[1])?,
        distance_set(&pairs[1], &pairs[0])?,
    ])
}

/// The min-max passes over `volume` (minmax.comp) for a `grid` of bricks of `brick_size`.
fn minmax_pass(
    ctx: &Context,
    volume: &VolumeTexture,
    (grid, brick_size): ([u32; 3], u32),
    buffers: &GridBuffers,
) -> Result<MinMaxPass> {
    let storage = [&buffers.minmax, &buffers.pairs[0], &buffers.pairs[1]];
    let minmax_set = image_and_storage_set(
        ctx,
        "brick min-max",
        volume.image(),
        volume.sampler(),
        storage,
    )?;
    let minmax_layouts = [minmax_set.layout()];
    let minmax_pipeline = |variant: &str| {
        let shader = format!("skipping/minmax.comp#{variant}");
        let constants = [brick_size, MINMAX_RUN];
        let bytes = push_bytes::<MinMaxPush>();
        Pipeline::compute_specialized(ctx, &shader, &minmax_layouts, bytes, &constants)
    };
    Ok(MinMaxPass {
        layers: minmax_pipeline("layers")?,
        apron: minmax_pipeline("apron")?,
        set: minmax_set,
        push: MinMaxPush {
            bricks: [grid[0], grid[1], grid[2], 0],
        },
    })
}

/// The visibility passes' set (visibility.comp): the transfer table, the opacity bins, the
/// min-max grid and the pairs the bricks pass writes.
fn visibility_set(
    ctx: &Context,
    transfer: &TransferTexture,
    buffers: &GridBuffers,
) -> Result<DescriptorSet> {
    let storage = [&buffers.bins, &buffers.minmax, &buffers.pairs[0]];
    image_and_storage_set(
        ctx,
        "brick visibility",
        transfer.image(),
        transfer.sampler(),
        storage,
    )
}

/// A compute set of a sampled image (binding 0) and three storage buffers (1 to 3).
fn image_and_storage_set(
    ctx: &Context,
    name: &str,
    image: &Image,
    sampler: &Sampler,
    storage: [&Buffer; 3],
) -> Result<DescriptorSet> {
    let set = DescriptorSet::new(
        ctx,
        &SAMPLED_AND_BUFFERS,
        vk::ShaderStageFlags::COMPUTE,
        name,
    )?;
    set.write_image(
        0,
        image.view(),
        sampler.raw(),
        vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
    );
    for (binding, buffer) in (1..).zip(storage) {
        set.write_buffer(binding, buffer);
    }
    Ok(set)
}

/// The distance passes' pipelines (distance.comp): `nearest`, `axis` and `combine`.
fn distance_pipelines(ctx: &Context, set: &DescriptorSet) -> Result<[Pipeline; 3]> {
    let distance_layouts = [set.layout()];
    let distance_pass = |variant: &str| {
        let shader = format!("skipping/distance.comp#{variant}");
        Pipeline::compute(
            ctx,
            &shader,
            &distance_layouts,
            push_bytes::<DistancePush>(),
        )
    };
    Ok([
        distance_pass("nearest")?,
        distance_pass("axis")?,
        distance_pass("combine")?,
    ])
}

impl BrickGrid {
    /// Computes the min-max grid of `volume` over bricks of `brick_size` and the flags for
    /// `transfer`. A bricked volume skips by the cells its pool's ranges were computed for
    /// as it was bricked (`BrickPool::skip_cells`, whatever `brick_size`).
    pub fn new(
        ctx: &Context,
        volume: &VolumeTexture,
        transfer: &TransferTexture,
        brick_size: u32,
    ) -> Result<Self> {
        let pool = volume.bricks();
        let brick_size = pool.map_or(brick_size.max(1), |p| p.skip_cells().0);
        let grid = volume.dims().map(|d| d.div_ceil(brick_size));
        let count = grid.iter().map(|&g| u64::from(g)).product::<u64>();
        let mut buffers = GridBuffers::new(ctx, count, pool.is_some())?;
        let distance_sets = distance_sets(ctx, &buffers)?;
        let (minmax_pass, scalar_mapping) = match pool {
            Some(pool) => {
                // The ranges are of the normalised scalar already.
                buffers
                    .minmax
                    .write(bytemuck::cast_slice(pool.skip_cells().1))?;
                (None, [0.0, 1.0])
            }
            None => (
                Some(minmax_pass(ctx, volume, (grid, brick_size), &buffers)?),
                volume.scalar_mapping(),
            ),
        };
        let set = visibility_set(ctx, transfer, &buffers)?;
        let layouts = [set.layout()];
        let visibility_pipeline = |variant: &str| {
            let shader = format!("skipping/visibility.comp#{variant}");
            Pipeline::compute(ctx, &shader, &layouts, push_bytes::<VisibilityPush>())
        };
        let [nearest_pipeline, distance_pipeline, combine_pipeline] =
            distance_pipelines(ctx, &distance_sets[0])?;
        let GridBuffers {
            minmax,
            bins,
            flags,
            pairs,
            queue,
        } = buffers;
        let grid_object = Self {
            ctx: ctx.clone(),
            grid,
            brick_size,
            scalar_mapping,
            bins_pipeline: visibility_pipeline("bins")?,
            bricks_pipeline: visibility_pipeline("bricks")?,
            minmax: RefCell::new(minmax),
            bins,
            flags,
            pairs,
            queue,
            set,
            distance_sets,
            nearest_pipeline,
            distance_pipeline,
            combine_pipeline,
            resident_cells: pool.map(BrickPool::resident_cells),
            minmax_pass,
        };
        grid_object.compute_on_upload()?;
        Ok(grid_object)
    }

    /// Computes the min-max grid and the flags of a new grid, and waits for them.
    fn compute_on_upload(&self) -> Result<()> {
        self.ctx.submit_and_wait(|cmd| {
            // SAFETY: `cmd` is recording; the volume and table are borrowed (by `new`, the
            // only caller) and everything else is ours until the wait ends.
            unsafe {
                self.cmd_volume_changed(cmd);
                cmd_memory_barrier(
                    self.ctx.device(),
                    cmd,
                    Access::ComputeStorageWrite,
                    Access::HostRead,
                );
            }
            Ok(())
        })
    }

    /// Recomputes the flags after the transfer table this grid was made with changed, and
    /// waits for them.
    ///
    /// # Safety
    /// The volume and transfer table the grid was made with must still be alive (it reads
    /// their views), and no other thread may submit to the context's queue meanwhile.
    pub unsafe fn update_visibility(&self) -> Result<()> {
        self.ctx.submit_and_wait(|cmd| {
            // SAFETY: `cmd` is recording outside a rendering scope; everything bound lives
            // until the wait ends.
            unsafe {
                self.cmd_update_visibility(cmd);
                cmd_memory_barrier(
                    self.ctx.device(),
                    cmd,
                    Access::ComputeStorageWrite,
                    Access::HostRead,
                );
            }
            Ok(())
        })
    }

    /// Records the recomputation of the min-max grid from the volume's voxels and then of the
    /// flags into `cmd` (a host's frame, after a `VolumeTexture::cmd_update`).
    ///
    /// # Safety
    /// As [`Self::cmd_update_visibility`], after the volume's update instead of the table's.
    pub unsafe fn cmd_volume_changed(&self, cmd: vk::CommandBuffer) {
        let device = self.ctx.device();
        if let Some(cells) = &self.resident_cells {
            // The pool's loads wait for every frame that samples it, so no frame reads the
            // grid while it is rewritten.
            let ranges = cells.lock().unwrap_or_else(|e| e.into_inner());
            if let Err(error) = self
                .minmax
                .borrow_mut()
                .write(bytemuck::cast_slice(&ranges))
            {
                log::error!("the skipping grid keeps its ranges: {error}");
            }
        }
        // SAFETY: upheld by the caller.
        unsafe {
            // The last visibility and distance passes read the min-max grid and used the pairs:
            // let them finish.
            cmd_memory_barrier(
                device,
                cmd,
                Access::ComputeStorageWrite,
                Access::ComputeStorageWrite,
            );
            // One invocation per run of bricks along z, then one per brick.
            let [x, y, z] = self.grid.map(u64::from);
            let runs = z.div_ceil(u64::from(MINMAX_RUN));
            let passes = self.minmax_pass.iter().flat_map(|pass| {
                [
                    (pass, &pass.layers, x * y * runs),
                    (pass, &pass.apron, self.brick_count()),
                ]
            });
            for (pass, pipeline, invocations) in passes {
                pipeline.bind(cmd, &[pass.set.raw()]);
                pipeline.push_constants(cmd, &pass.push);
                let (gx, gy) = groups_for(&self.ctx, invocations);
                device.cmd_dispatch(cmd, gx, gy, 1);
                cmd_memory_barrier(
                    device,
                    cmd,
                    Access::ComputeStorageWrite,
                    Access::ComputeStorageWrite,
                );
            }
            self.cmd_update_visibility(cmd);
        }
    }

    /// Records the flags' recomputation into `cmd` (a host's frame), after earlier frames'
    /// reads of them and before later ones.
    ///
    /// # Safety
    /// `cmd` is recording on this grid's device outside a rendering scope, after any update of
    /// the transfer table it reads; the grid outlives the commands.
    pub unsafe fn cmd_update_visibility(&self, cmd: vk::CommandBuffer) {
        let ctx = &self.ctx;
        let device = ctx.device();
        let count = self.brick_count();
        let [t0, k] = self.scalar_mapping;
        let push = VisibilityPush {
            mapping: [t0, k, 0.0, 0.0],
            count: count as u32,
            _pad: [0; 3],
        };
        // SAFETY: upheld by the caller.
        unsafe {
            // Earlier frames' ray casters read the flags: no overwriting before they finish.
            cmd_memory_barrier(
                device,
                cmd,
                Access::FragmentSampled,
                Access::ComputeStorageWrite,
            );
            self.bins_pipeline.bind(cmd, &[self.set.raw()]);
            self.bins_pipeline.push_constants(cmd, &push);
            device.cmd_dispatch(cmd, (BINS as u32).div_ceil(64), 1, 1);
            cmd_memory_barrier(
                device,
                cmd,
                Access::ComputeStorageWrite,
                Access::ComputeStorageWrite,
            );
            self.bricks_pipeline.bind(cmd, &[self.set.raw()]);
            self.bricks_pipeline.push_constants(cmd, &push);
            let (gx, gy) = groups_for(ctx, count);
            device.cmd_dispatch(cmd, gx, gy, 1);
            // Along x (pairs 0 to 1), y (back) and z (to 1 again), one invocation per row;
            // then packed from 1, one per brick.
            for pass in 0..4u32 {
                cmd_memory_barrier(
                    device,
                    cmd,
                    Access::ComputeStorageWrite,
                    Access::ComputeStorageWrite,
                );
                let (pipeline, invocations) = match pass {
                    0 => (&self.nearest_pipeline, count / u64::from(self.grid[0])),
                    1 | 2 => (
                        &self.distance_pipeline,
                        count / u64::from(self.grid[pass as usize]),
                    ),
                    _ => (&self.combine_pipeline, count),
                };
                pipeline.bind(cmd, &[self.distance_sets[pass as usize % 2].raw()]);
                let [x, y, z] = self.grid;
                let push = DistancePush {
                    grid: [x, y, z, pass],
                };
                pipeline.push_constants(cmd, &push);
                let (gx, gy) = groups_for(ctx, invocations);
                device.cmd_dispatch(cmd, gx, gy, 1);
            }
            cmd_memory_barrier(
                device,
                cmd,
                Access::ComputeStorageWrite,
                Access::FragmentSampled,
            );
        }
    }

    pub fn grid(&self) -> [u32; 3] {
        self.grid
    }

    pub fn brick_size(&self) -> u32 {
        self.brick_size
    }

    pub fn brick_count(&self) -> u64 {
        self.grid.iter().map(|&g| u64::from(g)).product()
    }

    /// The distances buffer (one `uint` per brick, x fastest: [`Self::distances`]), for
    /// binding in a renderer.
    pub fn flags(&self) -> &Buffer {
        &self.flags
    }

    /// Each brick's Chebyshev distance, in bricks, to the nearest brick of the other kind
    /// (65535 when there is none), [`VISIBLE`] set for a visible brick, as the GPU computed
    /// them (for tests and statistics).
    pub fn distances(&self) -> Result<Vec<u32>> {
        Ok(self
            .flags
            .mapped()?
            .chunks_exact(4)
            .map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    }

    /// Each brick's min and max texel over its voxels and their one-voxel apron, as the GPU
    /// computed them (for tests; after the grid's recorded passes, if any, have completed).
    pub fn min_max(&self) -> Result<Vec<[f32; 2]>> {
        let size = self.minmax.borrow().size();
        let readback = Buffer::new(
            &self.ctx,
            BufferDesc::readback(size, vk::BufferUsageFlags::TRANSFER_DST),
            "brick min-max readback",
        )?;
        self.ctx.submit_and_wait(|cmd| {
            let region = [vk::BufferCopy::default().size(size)];
            // SAFETY: `cmd` is recording; both buffers live until the wait ends, and the
            // grid's passes were waited for when they were submitted.
            unsafe {
                self.ctx.device().cmd_copy_buffer(
                    cmd,
                    self.minmax.borrow().raw(),
                    readback.raw(),
                    &region,
                );
                cmd_memory_barrier(
                    self.ctx.device(),
                    cmd,
                    Access::TransferWrite,
                    Access::HostRead,
                );
            }
            Ok(())
        })?;
        Ok(readback
            .mapped()?
            .chunks_exact(8)
            .map(|c| {
                let word = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
                [word(0), word(4)]
            })
            .collect())
    }

    /// Which bricks are visible under the transfer function.
    pub fn visible(&self) -> Result<Vec<bool>> {
        Ok(self
            .distances()?
            .into_iter()
            .map(|d| d & VISIBLE != 0)
            .collect())
    }

    /// Bytes of device memory the grid takes.
    pub fn gpu_bytes(&self) -> u64 {
        let pairs: u64 = self.pairs.iter().map(Buffer::size).sum();
        self.minmax.borrow().size()
            + self.bins.size()
            + self.flags.size()
            + pairs
            + self.queue.size()
    }
}

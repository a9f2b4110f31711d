//! Bricks and levels of detail (docs/MODEL.md, "Bricks and levels"): the layout a volume
//! larger than one 3D image is kept in. Level 0 is the volume; level `L + 1` halves each axis
//! of level `L` (`n` becomes `ceil(n / 2)`), each voxel the mean of the up to 8 it covers, in
//! the same box. Each level is cut into bricks of `brick_size` voxels per side that it owns,
//! stored with a halo of [`HALO`] voxels on every side, so that every sample a brick serves
//! (trilinear filtering, and on-the-fly gradients' differences one voxel either side) reads
//! only its own stored voxels. Each brick's range of normalised scalars over what its samples
//! read is what empty-space skipping and the choice of what to load go by.

use std::ops::Range;

use super::{Volume, VoxelData};
use crate::error::{Error, Result};

/// Voxels a stored brick has beyond those it owns on each side: a sample inside the owned
/// voxels' cells reads up to one voxel past them (trilinear), and its gradient one more
/// (central differences of trilinear samples one voxel either side).
pub const HALO: u32 = 2;

/// The voxels a brick owns per side: a power of two from 8 to 256.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BrickSize(u32);

impl BrickSize {
    /// The default, 32 voxels a side.
    pub const DEFAULT: Self = Self(32);

    pub fn new(voxels: u32) -> Result<Self> {
        Self::from_i64(i64::from(voxels))
    }

    /// [`Self::new`] of any integer (a scene file's).
    pub fn from_i64(voxels: i64) -> Result<Self> {
        match u32::try_from(voxels) {
            Ok(n) if n.is_power_of_two() && (8..=256).contains(&n) => Ok(Self(n)),
            _ => Err(Error::invalid(format!(
                "volume.brick_size {voxels} must be a power of two from 8 to 256"
            ))),
        }
    }

    /// The voxels a brick owns per side.
    pub fn voxels(self) -> u32 {
        self.0
    }

    /// The voxels a stored brick has per side: those it owns and the halo on both sides.
    pub fn stored(self) -> u32 {
        self.0 + 2 * HALO
    }
}

/// The size of level `level` of a volume of `dims`: each axis halved `level` times, rounding
/// up (never below 1).
pub fn level_dims(dims: [u32; 3], level: u32) -> [u32; 3] {
    dims.map(|n| (0..level).fold(n, |n, _| n.div_ceil(2)))
}

/// One level's grid of bricks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LevelGrid {
    pub level: u32,
    /// The level's voxels per axis.
    pub dims: [u32; 3],
    /// Its bricks per axis.
    pub bricks: [u32; 3],
}

impl LevelGrid {
    fn new(dims: [u32; 3], level: u32, size: BrickSize) -> Self {
        let dims = level_dims(dims, level);
        Self {
            level,
            dims,
            bricks: dims.map(|n| n.div_ceil(size.voxels())),
        }
    }

    /// The number of bricks.
    pub fn count(&self) -> u64 {
        self.bricks.iter().map(|&b| u64::from(b)).product()
    }

    /// The voxels brick `brick` owns along each axis (the last brick of an axis may own fewer).
    pub fn owned(&self, size: BrickSize, brick: [u32; 3]) -> [Range<u32>; 3] {
        std::array::from_fn(|axis| {
            let start = brick[axis] * size.voxels();
            start..(start + size.voxels()).min(self.dims[axis])
        })
    }

    /// The voxels brick `brick`'s samples read along each axis: what it owns and the halo,
    /// inside the level (past its edge the sampler clamps to the edge voxel).
    pub fn read(&self, size: BrickSize, brick: [u32; 3]) -> [Range<u32>; 3] {
        let owned = self.owned(size, brick);
        std::array::from_fn(|axis| {
            owned[axis].start.saturating_sub(HALO)..(owned[axis].end + HALO).min(self.dims[axis])
        })
    }

    /// The brick of index `index` (x fastest): [`Self::index`]'s inverse.
    pub fn brick_at(&self, index: u64) -> [u32; 3] {
        let [bx, by, _] = self.bricks.map(u64::from);
        [index % bx, index / bx % by, index / (bx * by)].map(|n| n as u32)
    }

    /// Brick `(i, j, k)`'s index, x fastest.
    pub fn index(&self, [i, j, k]: [u32; 3]) -> u64 {
        let [bx, by, _] = self.bricks.map(u64::from);
        (u64::from(k) * by + u64::from(j)) * bx + u64::from(i)
    }
}

/// The bricks of every level of a volume: levels 0, 1, .. up to the first that one brick
/// covers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BrickLayout {
    size: BrickSize,
    levels: Vec<LevelGrid>,
}

impl BrickLayout {
    pub fn new(dims: [u32; 3], size: BrickSize) -> Self {
        let mut levels = vec![LevelGrid::new(dims, 0, size)];
        while levels.last().is_some_and(|grid| grid.count() > 1) {
            levels.push(LevelGrid::new(dims, levels.len() as u32, size));
        }
        Self { size, levels }
    }

    pub fn size(&self) -> BrickSize {
        self.size
    }

    /// The levels, finest first.
    pub fn levels(&self) -> &[LevelGrid] {
        &self.levels
    }
}

/// Slots per axis of a pool of `count` bricks of `size` in a 3D image of at most `largest`
/// texels a side, `None` where they do not fit: as near a cube as the count allows, so that a
/// trilinear fetch's rows and slices lie close (the Colin27 head's 252 bricks of 32 in a row
/// of 113x3x1 slots took 1.19x the time of 7x6x6 on lavapipe).
pub fn pool_slots(count: u64, size: BrickSize, largest: u32) -> Option<[u32; 3]> {
    let per_axis = u64::from((largest / size.stored()).max(1));
    let count = count.max(1);
    let x = ((count as f64).cbrt().ceil() as u64).clamp(1, per_axis);
    let y = (((count.div_ceil(x)) as f64).sqrt().ceil() as u64).clamp(1, per_axis);
    let z = count.div_ceil(x * y);
    (z <= per_axis).then_some([x as u32, y as u32, z as u32])
}

/// The next level of `volume`: each axis halved, rounding up; voxel `(i, j, k)` the mean of the
/// voxels `(2i..2i+2, 2j..2j+2, 2k..2k+2)` that lie inside `volume` (8, or fewer at an odd
/// axis's end), rounded to the nearest value of an integer voxel type; the spacing stretched
/// so that the box stays the same (`n s / ceil(n / 2)`), the window and origin kept.
pub fn downsample(volume: &Volume) -> Result<Volume> {
    let dims = volume.dims();
    let coarse = level_dims(dims, 1);
    let [nx, ny, _] = dims.map(|n| n as usize);
    let data = volume.data();
    let mean = |[i, j, k]: [usize; 3]| {
        let span = |c: usize, n: u32| 2 * c..(2 * c + 2).min(n as usize);
        let (mut sum, mut count) = (0.0, 0u32);
        for z in span(k, dims[2]) {
            for y in span(j, dims[1]) {
                for x in span(i, dims[0]) {
                    sum += data.value((z * ny + y) * nx + x);
                    count += 1;
                }
            }
        }
        sum / f64::from(count)
    };
    let [cx, cy, cz] = coarse.map(|n| n as usize);
    let means = (0..cz)
        .flat_map(|k| (0..cy).flat_map(move |j| (0..cx).map(move |i| [i, j, k])))
        .map(mean);
    let voxels = match data {
        VoxelData::U8(_) => VoxelData::U8(means.map(|m| m.round() as u8).collect()),
        VoxelData::U16(_) => VoxelData::U16(means.map(|m| m.round() as u16).collect()),
        VoxelData::I16(_) => VoxelData::I16(means.map(|m| m.round() as i16).collect()),
        VoxelData::F32(_) => VoxelData::F32(means.map(|m| m as f32).collect()),
    };
    let spacing: [f64; 3] = std::array::from_fn(|axis| {
        volume.spacing()[axis] * (f64::from(dims[axis]) / f64::from(coarse[axis]))
    });
    Volume::with_origin(coarse, spacing, voxels, volume.origin())?.with_window(volume.window())
}

/// Each brick's `[min, max]` of the normalised scalar over the voxels its samples read
/// ([`LevelGrid::read`]), in brick index order: a brick whose range the transfer function
/// makes transparent holds nothing a ray can see.
pub fn brick_ranges(volume: &Volume, grid: &LevelGrid, size: BrickSize) -> Vec<[f32; 2]> {
    let [bx, by, bz] = grid.bricks;
    let mut ranges = Vec::with_capacity(grid.count() as usize);
    for k in 0..bz {
        for j in 0..by {
            for i in 0..bx {
                let [xs, ys, zs] = grid.read(size, [i, j, k]);
                let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
                for z in zs {
                    for y in ys.clone() {
                        for x in xs.clone() {
                            let s = volume.scalar(x, y, z);
                            lo = lo.min(s);
                            hi = hi.max(s);
                        }
                    }
                }
                ranges.push([lo as f32, hi as f32]);
            }
        }
    }
    ranges
}

/// Where a view's rays come from, in a level's voxel-centre coordinates (`p = t n - 1/2`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Viewpoint {
    /// A perspective eye: rays leave this point.
    Eye([f64; 3]),
    /// Orthographic rays, all in this direction.
    Direction([f64; 3]),
}

/// `bricks` of `grid` sorted back to front as seen from `viewpoint`: where one brick hides
/// another along any ray, the hidden one comes first, so that passes over consecutive runs
/// composite over each other (each ray's samples in a run are consecutive along it).
///
/// A ray moves monotonically along each axis, so the index of the brick it is in (the bricks
/// past the level's edges extended outwards, as the samples' brick is found) moves away from
/// the eye's brick on every axis at once: the sum of those distances (Manhattan, in bricks)
/// grows strictly along the ray, and sorting by it, largest first, is back to front.
/// Orthographic rays share one direction: the sum of the indices signed by it grows instead.
pub fn back_to_front(
    grid: &LevelGrid,
    size: BrickSize,
    viewpoint: Viewpoint,
    bricks: &[u64],
) -> Vec<u64> {
    let last = grid.bricks.map(|n| i64::from(n) - 1);
    let key = |brick: u64| -> i64 {
        let b = grid.brick_at(brick).map(i64::from);
        match viewpoint {
            Viewpoint::Eye(eye) => (0..3)
                .map(|a| {
                    let e = ((eye[a] / f64::from(size.voxels())).floor() as i64).clamp(0, last[a]);
                    (b[a] - e).abs()
                })
                .sum(),
            Viewpoint::Direction(d) => (0..3).map(|a| b[a] * d[a].signum() as i64).sum(),
        }
    };
    let mut sorted = bricks.to_vec();
    sorted.sort_by_key(|&b| std::cmp::Reverse((key(b), b)));
    sorted
}

/// Voxels per side of the cells empty-space skipping goes by inside a bricked volume's bricks
/// (a brick of 8 or more holds whole cells): an eighth of the bytes of the single image's
/// 4-voxel cells, and on lavapipe within 8 % of their speed (docs/PERFORMANCE.md).
pub const SKIP_CELL: u32 = 8;

/// Each `cell`-voxel cell's `[min, max]` of the normalised scalar over its voxels and a
/// one-voxel apron (inside the volume), x fastest: what the skipping grid's min-max pass
/// computes on the GPU for a single image, here on the host as the volume is bricked.
pub fn cell_ranges(volume: &Volume, cell: u32) -> Vec<[f32; 2]> {
    let dims = volume.dims();
    let cells = dims.map(|n| n.div_ceil(cell) as usize);
    let mut ranges = vec![[f32::INFINITY, f32::NEG_INFINITY]; cells.iter().product()];
    // The cells a voxel at `v` along an axis of `count` cells is in, the apron included.
    let cells_of = |v: u32, count: usize| {
        let own = (v / cell) as usize;
        let before = (v % cell == 0 && own > 0).then(|| own - 1);
        let after = (v % cell == cell - 1 && own + 1 < count).then_some(own + 1);
        [Some(own), before, after].into_iter().flatten()
    };
    let mut index = 0;
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let s = volume.scalar_at(index) as f32;
                index += 1;
                for cz in cells_of(z, cells[2]) {
                    for cy in cells_of(y, cells[1]) {
                        for cx in cells_of(x, cells[0]) {
                            let r = &mut ranges[(cz * cells[1] + cy) * cells[0] + cx];
                            r[0] = r[0].min(s);
                            r[1] = r[1].max(s);
                        }
                    }
                }
            }
        }
    }
    ranges
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_brick_size_is_a_power_of_two_from_8_to_256() {
        for bad in [0, 4, 7, 12, 48, 512] {
            let message = BrickSize::new(bad).expect_err("refused").to_string();
            assert!(message.contains(&format!("brick_size {bad} ")), "{message}");
        }
        for good in [8, 16, 32, 64, 128, 256] {
            let size = BrickSize::new(good).expect("a brick size");
            assert_eq!(size.stored(), good + 4);
        }
    }

    #[test]
    fn levels_halve_each_axis_rounding_up_until_one_brick_covers_the_level() {
        assert_eq!(level_dims([5, 8, 1], 1), [3, 4, 1]);
        assert_eq!(level_dims([5, 8, 1], 2), [2, 2, 1]);
        assert_eq!(level_dims([5, 8, 1], 3), [1, 1, 1]);
        let layout = BrickLayout::new([100, 40, 9], BrickSize::new(8).expect("size"));
        let grids: Vec<([u32; 3], [u32; 3])> =
            layout.levels().iter().map(|g| (g.dims, g.bricks)).collect();
        assert_eq!(
            grids,
            [
                ([100, 40, 9], [13, 5, 2]),
                ([50, 20, 5], [7, 3, 1]),
                ([25, 10, 3], [4, 2, 1]),
                ([13, 5, 2], [2, 1, 1]),
                ([7, 3, 1], [1, 1, 1]),
            ]
        );
        let finest = layout.levels()[0];
        let size = layout.size();
        assert_eq!(finest.owned(size, [12, 4, 1]), [96..100, 32..40, 8..9]);
        assert_eq!(finest.read(size, [12, 4, 1]), [94..100, 30..40, 6..9]);
        assert_eq!(finest.read(size, [0, 0, 0]), [0..10, 0..10, 0..9]);
        assert_eq!(finest.index([12, 4, 1]), 12 + 13 * (4 + 5));
    }

    #[test]
    fn a_coarser_level_is_the_mean_of_the_voxels_it_covers_in_the_same_box() {
        // 3 x 2 x 1: the odd axis's last coarse voxel covers one column.
        let volume = Volume::new(
            [3, 2, 1],
            [1.0, 2.0, 0.5],
            VoxelData::U8(vec![10, 20, 200, 31, 40, 100]),
        )
        .expect("volume")
        .with_window([0.0, 255.0])
        .expect("window");
        let coarse = downsample(&volume).expect("level 1");
        assert_eq!(coarse.dims(), [2, 1, 1]);
        // (10 + 20 + 31 + 40) / 4 = 25.25, (200 + 100) / 2 = 150.
        assert_eq!(coarse.data(), &VoxelData::U8(vec![25, 150]));
        assert_eq!(coarse.half_extent(), volume.half_extent());
        assert_eq!(coarse.window(), volume.window());
        let floats =
            Volume::new([2, 1, 1], [1.0; 3], VoxelData::F32(vec![0.25, 0.5])).expect("volume");
        let mean = downsample(&floats).expect("level 1");
        assert_eq!(mean.data(), &VoxelData::F32(vec![0.375]));
        assert_eq!(mean.window(), [0.25, 0.5]);
    }

    #[test]
    fn a_bricks_range_covers_every_voxel_its_samples_read() {
        let side = 20u32;
        let mut data = vec![0u16; (side * side * side) as usize];
        // One bright voxel at (9, 2, 17): read by the bricks of 8 whose owned voxels lie
        // within the halo of it along every axis.
        data[((17 * side + 2) * side + 9) as usize] = 1000;
        let volume = Volume::new([side; 3], [1.0; 3], VoxelData::U16(data)).expect("volume");
        let size = BrickSize::new(8).expect("size");
        let grid = BrickLayout::new([side; 3], size).levels()[0];
        let ranges = brick_ranges(&volume, &grid, size);
        assert_eq!(ranges.len(), 27);
        for (index, range) in ranges.iter().enumerate() {
            let brick = [index % 3, index / 3 % 3, index / 9].map(|b| b as u32);
            let reads = grid.read(size, brick);
            let sees = reads[0].contains(&9) && reads[1].contains(&2) && reads[2].contains(&17);
            assert_eq!(
                *range,
                [0.0, if sees { 1.0 } else { 0.0 }],
                "brick {brick:?}"
            );
        }
        // x = 9 is owned by brick 1 and in brick 0's halo (0..10); z = 17 by brick 2 and in
        // brick 1's halo (6..18): four bricks see it.
        assert_eq!(ranges.iter().filter(|r| r[1] == 1.0).count(), 4);
    }

    #[test]
    fn skipping_cells_cover_their_voxels_and_a_one_voxel_apron() {
        let dims = [19u32, 9, 13];
        let count = dims.iter().product::<u32>() as usize;
        // A hash of the index: every cell's range is its own.
        let data = (0..count as u32)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 20) as u16)
            .collect();
        let volume = Volume::new(dims, [1.0; 3], VoxelData::U16(data)).expect("volume");
        for cell in [4u32, 8] {
            let ranges = cell_ranges(&volume, cell);
            let cells = dims.map(|n| n.div_ceil(cell));
            assert_eq!(ranges.len(), cells.iter().product::<u32>() as usize);
            for (index, range) in ranges.iter().enumerate() {
                let index = index as u32;
                let at = [
                    index % cells[0],
                    index / cells[0] % cells[1],
                    index / (cells[0] * cells[1]),
                ];
                let span = |a: usize| {
                    (at[a] * cell).saturating_sub(1)..((at[a] + 1) * cell + 1).min(dims[a])
                };
                let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
                for z in span(2) {
                    for y in span(1) {
                        for x in span(0) {
                            let s = volume.scalar(x, y, z) as f32;
                            lo = lo.min(s);
                            hi = hi.max(s);
                        }
                    }
                }
                assert_eq!(*range, [lo, hi], "cell {at:?} of {cell}");
            }
        }
    }

    #[test]
    fn a_pools_slots_are_near_a_cube_within_the_largest_image() {
        let size = BrickSize::DEFAULT;
        assert_eq!(pool_slots(252, size, 4096), Some([7, 6, 6]));
        assert_eq!(pool_slots(1, size, 4096), Some([1, 1, 1]));
        for count in [2u64, 7, 64, 65, 1000, 32768] {
            let slots = pool_slots(count, size, 2048).expect("fits");
            let total: u64 = slots.iter().map(|&n| u64::from(n)).product();
            assert!(
                total >= count && slots.iter().all(|&n| n * 36 <= 2048),
                "{count}: {slots:?}"
            );
            assert!(
                total < count + u64::from(slots[0] * slots[1]),
                "{count}: {slots:?}"
            );
        }
        // 56 slots of 36 per axis in 2048.
        assert_eq!(pool_slots(56 * 56 * 56, size, 2048), Some([56, 56, 56]));
        assert_eq!(pool_slots(56 * 56 * 56 + 1, size, 2048), None);
    }

    #[test]
    fn back_to_front_puts_every_hidden_brick_before_what_hides_it() {
        let size = BrickSize::new(8).expect("size");
        let grid = LevelGrid::new([40, 24, 33], 0, size);
        let every: Vec<u64> = (0..grid.count()).collect();
        // March rays from each viewpoint through the grid's voxel space; along each, the
        // bricks met (front to back) must appear in the order reversed.
        let brick_of = |p: [f64; 3]| -> u64 {
            let b: [u32; 3] = std::array::from_fn(|a| {
                let v = p[a].floor().clamp(0.0, f64::from(grid.dims[a] - 1)) as u32;
                (v / size.voxels()).min(grid.bricks[a] - 1)
            });
            grid.index(b)
        };
        let mut rng = 12345u64;
        let mut unit = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for viewpoint in [
            Viewpoint::Eye([17.3, 9.1, 20.6]),
            Viewpoint::Eye([-30.0, 50.0, 16.0]),
            Viewpoint::Eye([39.5, -0.5, 70.0]),
            Viewpoint::Direction([0.3, -0.8, 0.52]),
            Viewpoint::Direction([0.0, 0.0, -1.0]),
        ] {
            let order = back_to_front(&grid, size, viewpoint, &every);
            let position: std::collections::HashMap<u64, usize> =
                order.iter().enumerate().map(|(i, &b)| (b, i)).collect();
            for _ in 0..200 {
                let target = [unit() * 40.0, unit() * 24.0, unit() * 33.0];
                let (origin, dir) = match viewpoint {
                    Viewpoint::Eye(e) => (e, std::array::from_fn(|a| target[a] - e[a])),
                    Viewpoint::Direction(d) => {
                        (std::array::from_fn(|a| target[a] - 100.0 * d[a]), d)
                    }
                };
                let mut last: Option<usize> = None;
                for step in 0..4000 {
                    let f = f64::from(step) / 2000.0;
                    let p: [f64; 3] = std::array::from_fn(|a| origin[a] + f * dir[a] * 2.0);
                    let at = position[&brick_of(p)];
                    if let Some(before) = last {
                        assert!(
                            at <= before,
                            "{viewpoint:?}: a brick further along a ray sorts later"
                        );
                    }
                    last = Some(at);
                }
            }
        }
    }
}

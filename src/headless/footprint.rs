//! What a scene will hold on the device, estimated from the scene and its volume's header
//! before anything is read or allocated: the same roles the resource report
//! ([`crate::vulkan::ResourceReport`]) lists afterwards, each sized from its extent and format.
//! [`super::load_probed_volume`] refuses a scene whose total exceeds what the
//! device (or the context's memory budget) has left, with the parts named.

use super::scene_renderer::rendering_method;
use crate::model::{Classification, Gradients};
use crate::render::methods::Derived;
use crate::scene::Scene;
use crate::volume::bricks::{pool_slots, BrickLayout, BrickSize, SKIP_CELL};
use crate::volume::pool::PAGE_ENTRY_BYTES;
use crate::vulkan::Role;

/// Bytes per role.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Footprint {
    pub parts: Vec<(Role, u64)>,
}

impl Footprint {
    pub fn total(&self) -> u64 {
        self.parts.iter().map(|(_, b)| b).sum()
    }

    /// `volume 256.0 MiB, gradient_volume 512.0 MiB, ...`, the largest first.
    pub fn describe(&self) -> String {
        let mut parts = self.parts.clone();
        parts.sort_by_key(|&(_, bytes)| std::cmp::Reverse(bytes));
        parts
            .iter()
            .filter(|(_, bytes)| *bytes > 0)
            .map(|(role, bytes)| format!("{} {}", role.name(), crate::error::mib(*bytes)))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The bytes of `role`.
    pub fn part(&self, role: Role) -> u64 {
        self.parts
            .iter()
            .filter(|(r, _)| *r == role)
            .map(|(_, b)| b)
            .sum()
    }

    fn add(&mut self, role: Role, bytes: u64) {
        match self.parts.iter_mut().find(|(r, _)| *r == role) {
            Some((_, total)) => *total += bytes,
            None => self.parts.push((role, bytes)),
        }
    }
}

/// A bricked volume's pool for [`scene_footprint`]: the brick size, the device's
/// `maxImageDimension3D`, and the slots (`None`: one for every brick).
pub type PoolShape = (BrickSize, u32, Option<u64>);

/// What rendering `scene` headless builds for a volume of `dims` stored in `texel_bytes` per
/// voxel (in one 3D image, or as `bricks` of that size), with a transfer table of
/// `table_texels`: the volume (or its brick pool and page table) and the tables, the target
/// (and the host depth where the scene has opaque quads), and what the method derives from
/// them (over the pool's texels for a bricked volume). `bricks` gives the brick size, the
/// device's `maxImageDimension3D` (which the pool's slot grid is packed within) and the
/// pool's slots (at most the bricks; `None`: one for every brick).
/// What the method derives is its row's `builds` (the method table). A scene its method
/// cannot render estimates as its nearest method does.
pub fn scene_footprint(
    scene: &Scene,
    (dims, bricks): ([u32; 3], Option<PoolShape>),
    texel_bytes: u64,
    table_texels: u32,
) -> Footprint {
    let level0 = bricks.map(|(size, largest, capacity)| {
        let count = BrickLayout::new(dims, size).levels()[0].count();
        let wanted = capacity.map_or(count, |c| c.clamp(1, count));
        // A pool no image holds is refused when it is made; estimated as one slot a brick.
        let slots = pool_slots(wanted, size, largest)
            .map_or(wanted, |s| s.iter().map(|&n| u64::from(n)).product());
        (count, slots * u64::from(size.stored()).pow(3))
    });
    // The texels of the image the volume is sampled from, which what it derives per texel
    // (gradients, classified voxels) matches.
    let voxels: u64 = match level0 {
        Some((_, texels)) => texels,
        None => dims.iter().map(|&n| u64::from(n)).product(),
    };
    let render = &scene.render;
    let pixels = u64::from(scene.camera.width) * u64::from(scene.camera.height);
    let target_texel = render.framebuffer.texel_bytes();
    let row = rendering_method(scene).row();
    let mut footprint = Footprint::default();
    match level0 {
        Some((count, _)) => {
            footprint.add(Role::BrickPool, voxels * texel_bytes);
            footprint.add(Role::PageTable, count * PAGE_ENTRY_BYTES);
        }
        None => footprint.add(Role::Volume, voxels * texel_bytes),
    }
    footprint.add(Role::TransferTable, u64::from(table_texels) * 16);
    footprint.add(Role::Target, pixels * target_texel);
    if !scene.opaque.is_empty() {
        footprint.add(Role::Target, pixels * 4);
    }
    let shaded = scene.shading.as_ref();
    if shaded.is_some_and(|s| s.gradients == Gradients::Precomputed) {
        footprint.add(Role::GradientVolume, voxels * 8);
    }
    let pre = scene.classification == Classification::Pre;
    let classified_texel = scene.classified_format.bytes();
    if pre {
        footprint.add(Role::ClassifiedVolume, voxels * classified_texel);
    }
    // What has segments (not an extremum's samples) looks their opacity or integral up.
    let segments = !render.compositing.is_extremum();
    for &derived in row.builds {
        let (role, bytes) = match derived {
            Derived::PreintegrationTable => (
                Role::PreintegrationTable,
                if scene.classification == Classification::PreIntegrated && segments {
                    crate::transfer::preintegrated::TABLE_BYTES
                } else {
                    0
                },
            ),
            Derived::StepTable => (
                Role::StepTable,
                if scene.classification == Classification::Post && segments {
                    u64::from(table_texels) * 16
                } else {
                    0
                },
            ),
            Derived::BrickGrid => {
                // A bricked volume skips by cells of its own size.
                let cell = match level0 {
                    Some(_) => SKIP_CELL,
                    None => crate::render::skipping::DEFAULT_BRICK_SIZE,
                };
                let cells: u64 = dims.iter().map(|&n| u64::from(n.div_ceil(cell))).product();
                let skips = render.empty_space_skipping;
                (Role::BrickGrid, if skips { cells * 32 } else { 0 })
            }
            Derived::SliceStacks => {
                let stacked = if pre { classified_texel } else { texel_bytes };
                (Role::SliceStacks, 3 * voxels * stacked)
            }
            Derived::LightBuffer => {
                let [w, h] = scene
                    .shadow
                    .as_ref()
                    .and_then(|s| s.light_resolution)
                    .unwrap_or([scene.camera.width, scene.camera.height]);
                (Role::LightBuffer, u64::from(w) * u64::from(h) * 8)
            }
            Derived::EyeBuffer => (Role::IntermediateTarget, pixels * target_texel),
            Derived::BlendIntermediate => {
                let over = render.compositing == crate::model::Compositing::Over;
                let bytes = if over { 0 } else { pixels * target_texel };
                (Role::IntermediateTarget, bytes)
            }
            Derived::PlaneStencil => {
                let drawn = scene.opaque.is_empty();
                (Role::IntermediateTarget, if drawn { pixels } else { 0 })
            }
            // Entry, rays, starts (RGBA32F), the accumulation and a depth buffer.
            Derived::MultipassTargets => (
                Role::IntermediateTarget,
                pixels * (3 * 16 + target_texel + 4),
            ),
        };
        if bytes > 0 {
            footprint.add(role, bytes);
        }
    }
    footprint
}

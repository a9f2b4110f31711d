//! The descriptor bindings every renderer shares, declared once on each side: here and in
//! `shaders/common/bindings.glsl` (which `frame.glsl` and `cast.glsl` include); a unit test
//! below holds the two lists equal, and the reflection test (`src/gpu_interface.rs`) checks
//! every shader's SPIR-V against the layouts built here. Set 0 binds:
//!
//! | binding | what |
//! |---|---|
//! | 0 | the frame's uniform block |
//! | 1 | the volume, a `sampler3D` |
//! | 2 | the transfer table, a `sampler1D` |
//! | 4 | precomputed gradients, a `sampler3D` (only when shading uses them) |
//! | 9 | the host's depth, a `sampler2D` (a 1x1 stand-in when the host gives none) |
//! | 10 | the classified volume of pre-interpolative classification, a `sampler3D` (a 1x1x1 stand-in under post) |
//! | 11 | the pre-integration table, a `sampler2D` (the depth stand-in when not pre-integrating) |
//! | 14 | where the volume is drawn in the target, a uniform block written as each frame is recorded |
//! | 15 | a bricked volume's page table, an `isampler3D` (a 1x1x1 stand-in for a single image) |
//! | 16 | a bricked volume's pool uniforms (`PoolUniforms`; zeros for a single image) |
//!
//! A bricked volume ([`VolumeTexture::bricks`]) binds its pool at 1, and the pipelines are
//! built with the constant `BRICKED` ([`SharedBindings::fragment_constants`]), which samples
//! every volume-shaped binding (1, 4, 10) through the page table.
//!
//! Bindings 3, 5 to 8, 12 and 13 are each method's own. Each frame in flight has a set of its own and
//! a uniform buffer of its own, so preparing frame `i + 1` never overwrites what frame `i`,
//! still on the GPU, reads.

use std::cell::{Cell, RefCell};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use ash::vk;

use super::renderer::{DepthView, TargetDesc, TargetView};
use super::Classify;
use crate::error::{Error, Result};
use crate::model::{ClassifiedFormat, Compositing, Gradients};
use crate::render::Renderer;
use crate::transfer::classified::ClassifiedVolume;
use crate::transfer::preintegrated::PreintegrationTable;
use crate::transfer::texture::TransferTexture;
use crate::volume::gradient::GradientVolume;
use crate::volume::pool::{BrickPool, PoolUniforms};
use crate::volume::texture::VolumeTexture;
use crate::vulkan::context::FrameSlots;
use crate::vulkan::descriptor::{BindingKind, DescriptorSet};
use crate::vulkan::interface::{gpu_block, Block};
use crate::vulkan::staging::clear_to_sampled;
use crate::vulkan::{Buffer, BufferDesc, Context, Image, ImageDesc, Sampler};
use crate::vulkan::{Role, SharedTexture};

pub(crate) const UNIFORMS: u32 = 0;
pub(crate) const VOLUME: u32 = 1;
pub(crate) const TRANSFER: u32 = 2;
pub(crate) const GRADIENTS: u32 = 4;
pub(crate) const DEPTH: u32 = 9;
pub(crate) const CLASSIFIED: u32 = 10;
pub(crate) const PREINTEGRATION: u32 = 11;
pub(crate) const REGION: u32 = 14;
pub(crate) const PAGE_TABLE: u32 = 15;
pub(crate) const POOL: u32 = 16;

gpu_block! {
    /// The uniform block `TargetRegion` of `shaders/common/bindings.glsl` (std140, 16 bytes):
    /// the offset of the target's region in its image, `[x, y, 0, 0]` pixels.
    pub(crate) struct RegionUniforms {
        pub(crate) offset: [f32; 4],
    }
}

/// Where a pass draws: onto the host's target (its region, anywhere in the image), or into an
/// image of the renderer's own, of the region's size (`ONTO_TARGET`, shaders/common/depth.glsl).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Pass {
    OntoTarget,
    Intermediate,
}

/// An image binding to rewrite in one frame's set when that frame is next recorded (its set
/// may still be in use by an earlier submission until then).
#[derive(Clone, Copy)]
struct PendingImage {
    binding: u32,
    view: vk::ImageView,
    sampler: vk::Sampler,
    layout: vk::ImageLayout,
}

/// The stages every renderer's set is visible to.
const STAGES: vk::ShaderStageFlags = vk::ShaderStageFlags::from_raw(
    vk::ShaderStageFlags::VERTEX.as_raw() | vk::ShaderStageFlags::FRAGMENT.as_raw(),
);

/// What a renderer derives from the volume and table besides sampling them: precomputed
/// gradients for shading, the classified volume of pre-interpolative classification, and the
/// pre-integration table for segments of this length (box units).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub(crate) struct Derived {
    pub gradients: Option<Gradients>,
    pub classify: Classify,
}

/// The [`crate::render::Renderer`] methods that forward voxel and transfer-function changes to
/// a renderer's `bindings` (its gradient volume, classified volume and pre-integration table;
/// or the field path given), for the renderers that derive nothing else.
macro_rules! forward_derived_updates {
    () => {
        $crate::render::bindings::forward_derived_updates!(bindings);
    };
    ($($field:ident).+) => {
        unsafe fn cmd_volume_changed(&self, cmd: ash::vk::CommandBuffer) {
            // SAFETY: forwarded from the caller.
            unsafe { self.$($field).+.cmd_volume_changed(cmd) };
        }

        /// Reclassifies, or rebuilds the pre-integration table, where there is one.
        unsafe fn transfer_changed(&mut self) -> $crate::error::Result<()> {
            // SAFETY: forwarded from the caller.
            unsafe { self.$($field).+.transfer_changed() }
        }

        unsafe fn cmd_transfer_changed(&self, cmd: ash::vk::CommandBuffer) {
            // SAFETY: forwarded from the caller.
            unsafe { self.$($field).+.cmd_transfer_changed(cmd) };
        }
    };
}
pub(crate) use forward_derived_updates;

/// A renderer's descriptor sets (one per frame in flight) with the shared bindings written,
/// their uniform buffers, and the gradient volume when shading asks for precomputed gradients.
pub(crate) struct SharedBindings {
    /// The volume and transfer table the sets name, and a bricked volume's page table, held
    /// while the renderer lives.
    _sampled: Vec<SharedTexture>,
    /// Whether the volume is bricked (the constant `BRICKED`).
    bricked: bool,
    /// What the sets bind at [`PAGE_TABLE`] and [`POOL`]: a bricked volume's pool uniforms,
    /// or the stand-ins of a single image.
    _pool: (Buffer, Option<Image>),
    /// The transfer table's replacement count, and the one what the renderer derives from the
    /// table (classified volume, pre-integration table, empty-space flags) was last
    /// recomputed for: a renderer follows a replaced table by itself ([`Self::table_replaced`]).
    table_generation: (Arc<AtomicU64>, Cell<u64>),
    sets: Vec<DescriptorSet>,
    uniforms: Vec<Buffer>,
    /// Each frame's [`RegionUniforms`], written while the frame is recorded.
    regions: Vec<RefCell<Buffer>>,
    /// Per frame, the image bindings to rewrite when it is next recorded ([`Self::write_image_later`]).
    pending: RefCell<Vec<Vec<PendingImage>>>,
    depth_sampler: Sampler,
    no_depth: Image,
    /// Bound at [`CLASSIFIED`] when there is no classified volume.
    _no_classified: Option<Image>,
    pub(crate) gradients: Option<GradientVolume>,
    pub(crate) classified: Option<ClassifiedVolume>,
    pub(crate) preintegration: Option<PreintegrationTable>,
}

impl SharedBindings {
    /// The fragment shaders' specialization constants for `compositing` under these bindings,
    /// drawing into `target`, for a pass `onto` the target or into an image of the renderer's
    /// own: `[mode, pre-classified, pre-integrated, host depth, 0, onto target, bricked]`
    /// (index 4 is the ray caster's `STEP_TABLE`, which it sets). The `MODE`
    /// (`shaders/raycast/cast.glsl`, `shaders/slicing/slice.frag`) is 0 emission-absorption,
    /// 1 x-ray, 2 MIP, 3 MinIP: a constant, not a uniform, so a shader is compiled for one
    /// mode (and lavapipe does not recompile it per draw).
    pub(crate) fn fragment_constants(
        &self,
        compositing: Compositing,
        target: &TargetDesc,
        onto: Pass,
    ) -> [u32; 7] {
        let mode = match compositing {
            Compositing::Under | Compositing::Over => 0,
            Compositing::XRay => 1,
            Compositing::Mip => 2,
            Compositing::MinIp => 3,
        };
        [
            mode,
            u32::from(self.classified.is_some()),
            u32::from(self.preintegration.is_some()),
            u32::from(target.depth_format.is_some()),
            0,
            u32::from(onto == Pass::OntoTarget),
            u32::from(self.bricked),
        ]
    }

    /// The set's layout: the shared bindings, [`GRADIENTS`] where gradients are
    /// precomputed, and the method's `own` (binding, kind) pairs.
    fn layout_bindings(precomputed: bool, own: &[(u32, BindingKind)]) -> Vec<(u32, BindingKind)> {
        let mut bindings = vec![
            (UNIFORMS, BindingKind::Uniform),
            (REGION, BindingKind::Uniform),
            (VOLUME, BindingKind::Sampled),
            (TRANSFER, BindingKind::Sampled),
            (DEPTH, BindingKind::Sampled),
            (CLASSIFIED, BindingKind::Sampled),
            (PREINTEGRATION, BindingKind::Sampled),
            (PAGE_TABLE, BindingKind::Sampled),
            (POOL, BindingKind::Uniform),
        ];
        if precomputed {
            bindings.push((GRADIENTS, BindingKind::Sampled));
        }
        bindings.extend_from_slice(own);
        bindings
    }

    /// The interface of `shader` in a method whose sets hold these bindings, `own` and
    /// uniform block `U` (every binding it may have: gradients included), for the
    /// reflection test.
    #[cfg(test)]
    pub(crate) fn interface<U: Block>(
        shader: &str,
        own: &[(u32, BindingKind)],
    ) -> crate::vulkan::interface::ShaderInterface {
        crate::vulkan::interface::ShaderInterface::new(
            shader,
            STAGES,
            &Self::layout_bindings(true, own),
        )
        .uniform::<U>(UNIFORMS)
        .uniform::<RegionUniforms>(REGION)
        .uniform::<PoolUniforms>(POOL)
    }

    /// Creates `frames` sets with the shared bindings and the method's `own` (binding, kind)
    /// pairs, host-visible buffers for uniform block `U`, the gradient volume at binding 4
    /// for precomputed gradients and the classified volume at binding 10 for
    /// pre-interpolative classification. The method writes its own bindings.
    pub(crate) fn new<U: Block>(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        derived: Derived,
        own: &[(u32, BindingKind)],
        (frames, name): (u32, &str),
    ) -> Result<Self> {
        let precomputed = derived.gradients == Some(Gradients::Precomputed);
        let bindings = Self::layout_bindings(precomputed, own);
        let uniform_bytes = std::mem::size_of::<U>() as u64;
        let no_depth = stand_in(
            ctx,
            ImageDesc::new_2d(vk::Format::R32_SFLOAT, [1, 1]),
            "no host depth",
        )?;
        let classified = derived
            .classify
            .classified()
            .map(|format| ClassifiedVolume::compute(ctx, (volume, transfer), format))
            .transpose()?;
        let (no_classified, (classified_view, classified_sampler)) = match &classified {
            Some(c) => (None, (c.image().view(), c.sampler().raw())),
            None => {
                let image = stand_in(
                    ctx,
                    ImageDesc::new_3d(ClassifiedFormat::Rgba16f.vk(), [1, 1, 1]),
                    "no classified volume",
                )?;
                let binding = (image.view(), volume.sampler().raw());
                (Some(image), binding)
            }
        };
        let depth_sampler = Sampler::nearest_clamp(ctx, "host depth sampler")?;
        let preintegration = derived
            .classify
            .preintegration()
            .map(|length| PreintegrationTable::compute(ctx, transfer, length))
            .transpose()?;
        let (table_view, table_sampler) = preintegration
            .as_ref()
            .map_or((no_depth.view(), depth_sampler.raw()), |t| {
                (t.image().view(), t.sampler().raw())
            });
        let sampled = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        let (pool_uniforms, page_table, (page_view, page_sampler)) =
            pool_bindings(ctx, volume, &depth_sampler)?;
        let mut sets = Vec::new();
        let mut uniforms = Vec::new();
        let mut regions = Vec::new();
        for frame in 0..frames.max(1) {
            let set = DescriptorSet::with_bindings(
                ctx,
                &bindings,
                STAGES,
                &format!("{name} frame {frame}"),
            )?;
            let buffer = Buffer::new(
                ctx,
                BufferDesc::upload(uniform_bytes, vk::BufferUsageFlags::UNIFORM_BUFFER)
                    .role(Role::Uniforms),
                &format!("{name} uniforms, frame {frame}"),
            )?;
            set.write_buffer(UNIFORMS, &buffer);
            let region = Buffer::new(
                ctx,
                BufferDesc::upload(
                    std::mem::size_of::<RegionUniforms>() as u64,
                    vk::BufferUsageFlags::UNIFORM_BUFFER,
                )
                .role(Role::Uniforms),
                &format!("{name} target region, frame {frame}"),
            )?;
            set.write_buffer(REGION, &region);
            regions.push(RefCell::new(region));
            set.write_image(
                VOLUME,
                volume.image().view(),
                volume.sampler().raw(),
                sampled,
            );
            set.write_image(
                TRANSFER,
                transfer.image().view(),
                transfer.sampler().raw(),
                sampled,
            );
            set.write_image(DEPTH, no_depth.view(), depth_sampler.raw(), sampled);
            set.write_image(CLASSIFIED, classified_view, classified_sampler, sampled);
            set.write_image(PREINTEGRATION, table_view, table_sampler, sampled);
            set.write_image(PAGE_TABLE, page_view, page_sampler, sampled);
            set.write_buffer(POOL, &pool_uniforms);
            sets.push(set);
            uniforms.push(buffer);
        }
        let gradients = precomputed
            .then(|| GradientVolume::compute(ctx, volume))
            .transpose()?;
        let generation = transfer.shared_generation();
        let seen = Cell::new(generation.load(Ordering::Relaxed));
        let mut held = vec![volume.share(), transfer.share()];
        held.extend(volume.bricks().map(BrickPool::share_page_table));
        let shared = Self {
            _sampled: held,
            bricked: volume.bricks().is_some(),
            _pool: (pool_uniforms, page_table),
            table_generation: (generation, seen),
            pending: RefCell::new(vec![Vec::new(); sets.len()]),
            sets,
            uniforms,
            regions,
            depth_sampler,
            no_depth,
            _no_classified: no_classified,
            gradients,
            classified,
            preintegration,
        };
        if let Some(g) = &shared.gradients {
            shared.write_image(GRADIENTS, g.image().view(), g.sampler().raw(), sampled);
        }
        Ok(shared)
    }

    /// Records the recomputation of the gradients and the classified volume, where there are.
    ///
    /// # Safety
    /// As [`GradientVolume::cmd_recompute`].
    pub(crate) unsafe fn cmd_volume_changed(&self, cmd: vk::CommandBuffer) {
        // SAFETY: forwarded from the caller.
        unsafe {
            if let Some(gradients) = &self.gradients {
                gradients.cmd_recompute(cmd);
            }
            self.cmd_transfer_changed(cmd);
        }
    }

    /// Whether the transfer table was replaced since what the renderer derives from it was
    /// last recomputed: its `cmd_draw` then records the recomputation first.
    pub(crate) fn table_replaced(&self) -> bool {
        let (generation, seen) = &self.table_generation;
        generation.load(Ordering::Relaxed) != seen.get()
    }

    fn table_followed(&self) {
        let (generation, seen) = &self.table_generation;
        seen.set(generation.load(Ordering::Relaxed));
    }

    /// Records the reclassification or the pre-integration table's rebuild, where there is
    /// one.
    ///
    /// # Safety
    /// As [`ClassifiedVolume::cmd_reclassify`].
    pub(crate) unsafe fn cmd_transfer_changed(&self, cmd: vk::CommandBuffer) {
        self.table_followed();
        // SAFETY: forwarded from the caller.
        unsafe {
            if let Some(classified) = &self.classified {
                classified.cmd_reclassify(cmd);
            }
            if let Some(table) = &self.preintegration {
                table.cmd_rebuild(cmd);
            }
        }
    }

    /// [`Self::cmd_transfer_changed`], submitted and waited for.
    ///
    /// # Safety
    /// As [`ClassifiedVolume::reclassify`].
    pub(crate) unsafe fn transfer_changed(&self) -> Result<()> {
        self.table_followed();
        // SAFETY: forwarded from the caller.
        unsafe {
            if let Some(classified) = &self.classified {
                classified.reclassify()?;
            }
            match &self.preintegration {
                Some(table) => table.rebuild(),
                None => Ok(()),
            }
        }
    }

    /// The sets' layout (they are all alike).
    pub(crate) fn layout(&self) -> vk::DescriptorSetLayout {
        self.sets[0].layout()
    }

    /// Frame `frame`'s set.
    pub(crate) fn set(&self, frame: usize) -> Result<vk::DescriptorSet> {
        self.sets
            .get(frame)
            .map(DescriptorSet::raw)
            .ok_or_else(|| self.frame_error(frame))
    }

    /// Writes frame `frame`'s uniforms (the block the sets were made for).
    pub(crate) fn write_uniforms<U: Block>(&mut self, frame: usize, uniforms: &U) -> Result<()> {
        let error = self.frame_error(frame);
        let buffer = self.uniforms.get_mut(frame).ok_or(error)?;
        buffer.write(bytemuck::bytes_of(uniforms))
    }

    fn frame_error(&self, frame: usize) -> Error {
        Error::invalid(format!(
            "frame index {frame} is not below the {} frames in flight the renderer was made for",
            self.sets.len()
        ))
    }

    /// Points `binding` of every frame's set at `view`.
    pub(crate) fn write_image(
        &self,
        binding: u32,
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    ) {
        for set in &self.sets {
            set.write_image(binding, view, sampler, layout);
        }
    }

    /// Points `binding` of every frame's set at `view` as each frame is next recorded, when no
    /// submission still uses its set: how a renderer rebinds the images a resize replaced.
    pub(crate) fn write_image_later(
        &self,
        binding: u32,
        view: vk::ImageView,
        sampler: vk::Sampler,
        layout: vk::ImageLayout,
    ) {
        let write = PendingImage {
            binding,
            view,
            sampler,
            layout,
        };
        for frame in self.pending.borrow_mut().iter_mut() {
            frame.retain(|w| w.binding != binding);
            frame.push(write);
        }
    }

    /// Points `binding` of frame `frame`'s set at `view` in `layout`, under the conditions of
    /// [`Self::cmd_enter_frame`].
    pub(crate) fn write_frame_image(
        &self,
        frame: usize,
        binding: u32,
        (view, sampler): (vk::ImageView, vk::Sampler),
        layout: vk::ImageLayout,
    ) -> Result<()> {
        let set = self
            .sets
            .get(frame)
            .ok_or_else(|| self.frame_error(frame))?;
        set.write_image(binding, view, sampler, layout);
        Ok(())
    }

    /// Points `binding` of every frame's set at `buffer`.
    pub(crate) fn write_buffer(&self, binding: u32, buffer: &Buffer) {
        for set in &self.sets {
            set.write_buffer(binding, buffer);
        }
    }

    /// The start of every frame's recording into `cmd`, outside a rendering scope, for a
    /// `target` already checked against the renderer's description
    /// (`FramePlans::for_recording`): notes the frame recorded (`slots`), records what follows
    /// a replaced table (`renderer`'s `cmd_transfer_changed`), points frame `frame`'s depth
    /// binding at the target's depth, applies the rewrites waiting for the frame, writes the
    /// target's region, and returns the frame's set.
    ///
    /// # Safety
    /// As [`Renderer::cmd_transfer_changed`]: `cmd` is recording outside a rendering scope,
    /// after the table's latest update; `renderer` owns these bindings.
    pub(crate) unsafe fn cmd_enter_frame(
        &self,
        cmd: vk::CommandBuffer,
        frame: usize,
        target: &TargetView,
        (slots, renderer): (&FrameSlots, &dyn Renderer),
    ) -> Result<vk::DescriptorSet> {
        slots.recorded(cmd, frame);
        if self.table_replaced() {
            // SAFETY: upheld by the caller.
            unsafe { renderer.cmd_transfer_changed(cmd) };
        }
        self.bind_depth(frame, target.depth)?;
        let set = self.set(frame)?;
        let pending = std::mem::take(&mut self.pending.borrow_mut()[frame]);
        for w in pending {
            self.sets[frame].write_image(w.binding, w.view, w.sampler, w.layout);
        }
        let region = RegionUniforms {
            offset: target.region_uniform(),
        };
        self.regions[frame]
            .borrow_mut()
            .write(bytemuck::bytes_of(&region))?;
        Ok(set)
    }

    /// Points frame `frame`'s depth binding at the host's depth (or the stand-in). Rewritten
    /// on every frame, not cached by handle: a host may destroy a view and get the same handle
    /// value back for a new one. Called while recording frame `frame`, whose set no pending
    /// command buffer uses (the host waited for the frame's previous use).
    fn bind_depth(&self, frame: usize, depth: Option<DepthView>) -> Result<()> {
        let (view, layout) = depth.map_or(
            (
                self.no_depth.view(),
                vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL,
            ),
            |d| (d.view, d.layout),
        );
        self.write_frame_image(frame, DEPTH, (view, self.depth_sampler.raw()), layout)
    }
}

/// The buffer bound at [`POOL`] (the pool's uniforms, or zeros), the stand-in bound at
/// [`PAGE_TABLE`] for a single image, and what that binding names (the page table, or the
/// stand-in with the `nearest` sampler).
fn pool_bindings(
    ctx: &Context,
    volume: &VolumeTexture,
    nearest: &Sampler,
) -> Result<(Buffer, Option<Image>, (vk::ImageView, vk::Sampler))> {
    let uniforms = volume
        .bricks()
        .map_or_else(PoolUniforms::default, BrickPool::uniforms);
    let buffer = Buffer::uniform_holding(ctx, &uniforms, (Role::Uniforms, "brick pool uniforms"))?;
    if let Some(bricks) = volume.bricks() {
        let (table, table_sampler) = bricks.page_table();
        return Ok((buffer, None, (table.view(), table_sampler.raw())));
    }
    let image = stand_in(
        ctx,
        ImageDesc::new_3d(vk::Format::R32G32B32A32_SINT, [1, 1, 1]),
        "no page table",
    )?;
    let binding = (image.view(), nearest.raw());
    Ok((buffer, Some(image), binding))
}

/// A cleared image of `desc` in `SHADER_READ_ONLY_OPTIMAL` for a binding with nothing to bind
/// (no host depth, no classified volume): the shaders never read it then, but every binding
/// must hold a valid image.
fn stand_in(ctx: &Context, desc: ImageDesc, name: &str) -> Result<Image> {
    let image = Image::new(
        ctx,
        desc.usage(vk::ImageUsageFlags::SAMPLED | vk::ImageUsageFlags::TRANSFER_DST)
            .role(Role::Placeholder),
        name,
    )?;
    clear_to_sampled(ctx, &image)?;
    Ok(image)
}

#[cfg(test)]
mod tests {
    /// `shaders/common/bindings.glsl`, whose `#define BINDING_<NAME> <n>` lines are the
    /// shaders' side of the numbers here.
    const GLSL: &str = include_str!("../../shaders/common/bindings.glsl");

    #[test]
    fn the_shared_bindings_match_the_glsl_include() {
        let ours = [
            ("UNIFORMS", super::UNIFORMS),
            ("VOLUME", super::VOLUME),
            ("TRANSFER", super::TRANSFER),
            ("GRADIENTS", super::GRADIENTS),
            ("DEPTH", super::DEPTH),
            ("CLASSIFIED", super::CLASSIFIED),
            ("PREINTEGRATION", super::PREINTEGRATION),
            ("REGION", super::REGION),
            ("PAGE_TABLE", super::PAGE_TABLE),
            ("POOL", super::POOL),
        ];
        let mut theirs: Vec<(&str, u32)> = GLSL
            .lines()
            .filter_map(|line| line.trim().strip_prefix("#define BINDING_"))
            .map(|rest| {
                let (name, number) = rest.split_once(' ').expect("#define BINDING_NAME n");
                (name, number.trim().parse().expect("a binding number"))
            })
            .collect();
        theirs.sort_by_key(|&(_, n)| n);
        assert_eq!(theirs, ours);
    }
}

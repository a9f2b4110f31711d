//! Multi-pass GPU ray casting (`method = "raycast-multipass"`), as the course describes it
//! (Krüger & Westermann 2003):
//!
//! 1. the box's front faces are rasterised into an entry texture;
//! 2. its back faces into the ray texture (direction in RGB, length in A) and a start texture
//!    (the entry, or the eye for a camera inside the box);
//! 3. ray-marching passes of `steps_per_pass` steps each composite their stretch of every ray
//!    front to back into an accumulation texture by blending;
//! 4. between marching passes, a check pass marks in the depth buffer the rays whose opacity
//!    passed the early-termination threshold or that left the box, so that the next marching
//!    pass skips them by the early depth test;
//! 5. a last pass composites the accumulation over the target (x-ray: multiplies it).
//!
//! Emission-absorption and x-ray only (MIP/MinIP cast in one pass with `raycast`); shading as
//! in the single-pass caster; no empty-space skipping.

use ash::vk;

use super::{cast_uniforms, derived, CastOptions, CastUniforms};
use crate::error::{Error, Result};
use crate::model::{Compositing, Gradients, Method};
use crate::render::bindings::{forward_derived_updates, Pass, SharedBindings};
use crate::render::blend;
use crate::render::composite::{cmd_enter_target, cmd_set_region, composite_blend, onto_target};
use crate::render::geometry::RenderGeometry;
use crate::render::renderer::{end_pass, PassMarks, Recording};
use crate::render::renderer::{
    FramePlan, FramePlans, FrameSettings, Renderer, TargetDesc, TargetView,
};
use crate::target::TargetFormat;
use crate::transfer::texture::TransferTexture;
use crate::volume::texture::VolumeTexture;
use crate::vulkan::barrier::{
    cmd_image_barrier, cmd_image_barriers, image_barrier, image_barrier_aspect,
};
use crate::vulkan::context::FrameSlots;
use crate::vulkan::descriptor::BindingKind;
use crate::vulkan::interface::{gpu_block, push_bytes};
use crate::vulkan::pipeline::{DepthDesc, GraphicsDesc, Pipeline};
use crate::vulkan::rendering::{cmd_begin_rendering, Load};
use crate::vulkan::Role;
use crate::vulkan::{Access, Context, Image, ImageDesc, Sampler};

/// Marching steps per pass unless told otherwise.
pub const DEFAULT_STEPS_PER_PASS: u32 = 64;

const POSITION_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;
const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

/// This caster's own bindings (`shaders/raycast/multipass.frag`): the entry, ray, start and
/// accumulation textures.
const ENTRY_BINDING: u32 = 5;
const RAYS_BINDING: u32 = 6;
const STARTS_BINDING: u32 = 7;
const ACCUMULATED_BINDING: u32 = 8;
const OWN_BINDINGS: [(u32, BindingKind); 4] = [
    (ENTRY_BINDING, BindingKind::Sampled),
    (RAYS_BINDING, BindingKind::Sampled),
    (STARTS_BINDING, BindingKind::Sampled),
    (ACCUMULATED_BINDING, BindingKind::Sampled),
];

gpu_block! {
    /// The push constants of `shaders/raycast/multipass.frag`.
    struct MultipassPush {
        pass_index: u32,
        steps_per_pass: u32,
    }
}

/// The multi-pass caster's shaders' interfaces, for the reflection test.
#[cfg(test)]
pub(crate) fn interface() -> Vec<crate::vulkan::interface::ShaderInterface> {
    [
        "raycast/box.vert",
        "common/fullscreen.vert",
        "raycast/multipass.frag#",
    ]
    .map(|shader| {
        SharedBindings::interface::<CastUniforms>(shader, &OWN_BINDINGS).push::<MultipassPush>()
    })
    .to_vec()
}

struct Passes {
    entry: Pipeline,
    rays: Pipeline,
    march: Pipeline,
    check: Pipeline,
    resolve: Pipeline,
}

/// The multi-pass ray caster for one volume, transfer table, options and target size.
pub struct MultipassRaycaster {
    // First, so it drops first: waits for frames in flight before anything below is freed.
    /// Declares frames complete and notes those recorded (`vulkan::retire`).
    slots: FrameSlots,
    ctx: Context,
    options: CastOptions,
    steps_per_pass: u32,
    bindings: SharedBindings,
    passes: Passes,
    images: Images,
    sampler: Sampler,
    geometry: RenderGeometry,
    target: TargetDesc,
    pass_counts: FramePlans<u32>,
}

impl MultipassRaycaster {
    pub fn new(
        ctx: &Context,
        (volume, transfer): (&VolumeTexture, &TransferTexture),
        options: CastOptions,
        target: &TargetDesc,
        steps_per_pass: u32,
    ) -> Result<Self> {
        target.validate(ctx)?;
        let extent = target.extent;
        if !matches!(
            options.compositing,
            Compositing::Under | Compositing::Over | Compositing::XRay
        ) {
            return Err(Error::invalid(format!(
                "raycast-multipass composites under, over or xray, not {} (use raycast)",
                options.compositing.name()
            )));
        }
        if steps_per_pass == 0 {
            return Err(Error::invalid(
                "raycast-multipass needs at least one step per pass",
            ));
        }
        let blendable =
            vk::FormatFeatureFlags::COLOR_ATTACHMENT_BLEND | vk::FormatFeatureFlags::SAMPLED_IMAGE;
        if !ctx
            .format_features(options.framebuffer.vk())
            .contains(blendable)
        {
            return Err(Error::FormatUnsupported {
                format: options.framebuffer.vk(),
                feature: "blending and sampling as the accumulation image",
            });
        }
        let depth_features = ctx.format_features(DEPTH_FORMAT);
        if !depth_features.contains(vk::FormatFeatureFlags::DEPTH_STENCIL_ATTACHMENT) {
            return Err(Error::FormatUnsupported {
                format: DEPTH_FORMAT,
                feature: "depth attachment",
            });
        }
        let own = OWN_BINDINGS;
        let gradients = options.shading.map(|(_, g)| g);
        let bindings = SharedBindings::new::<CastUniforms>(
            ctx,
            (volume, transfer),
            derived(&options),
            &own,
            (target.frames_in_flight, "raycast-multipass"),
        )?;
        let images = Images::new(ctx, extent, options.framebuffer)?;
        let sampler = Sampler::nearest_clamp(ctx, "multipass sampler")?;
        images.bind(&bindings, &sampler, SharedBindings::write_image);
        let passes = Self::pipelines(ctx, &bindings, &options, target, gradients)?;
        Ok(Self {
            slots: FrameSlots::new(ctx),
            ctx: ctx.clone(),
            options,
            steps_per_pass,
            bindings,
            passes,
            images,
            sampler,
            geometry: RenderGeometry::new(volume, transfer),
            target: *target,
            pass_counts: FramePlans::new(target, "MultipassRaycaster"),
        })
    }

    fn pipelines(
        ctx: &Context,
        bindings: &SharedBindings,
        options: &CastOptions,
        target: &TargetDesc,
        gradients: Option<Gradients>,
    ) -> Result<Passes> {
        let layouts = [bindings.layout()];
        let positions = [POSITION_FORMAT];
        let ray_outputs = [POSITION_FORMAT, POSITION_FORMAT];
        let accumulation = [options.framebuffer.vk()];
        let constants =
            bindings.fragment_constants(options.compositing, target, Pass::Intermediate);
        let onto_constants =
            bindings.fragment_constants(options.compositing, target, Pass::OntoTarget);
        let target_formats = [target.color_format];
        let frag = "raycast/multipass.frag";
        let variant = |name: &str| format!("{frag}#{name}");
        // Every pass but the resolve draws into the caster's own images.
        let build = |vertex: &str, fragment: String, formats: &[vk::Format], blend, depth| {
            let onto = fragment.ends_with("#resolve");
            let desc = GraphicsDesc {
                push_constant_bytes: push_bytes::<MultipassPush>(),
                depth,
                fragment_constants: if onto { &onto_constants } else { &constants },
                ..GraphicsDesc::new(vertex, &fragment, &layouts, formats, blend)
            };
            let desc = if onto {
                onto_target(desc, target)
            } else {
                desc
            };
            Pipeline::graphics(ctx, &desc)
        };
        let depth = |test, write, compare| {
            Some(DepthDesc {
                format: DEPTH_FORMAT,
                test,
                write,
                compare,
            })
        };
        let march_variant = match gradients {
            None => "march",
            Some(Gradients::OnTheFly) => "march_shaded",
            Some(Gradients::Precomputed) => "march_shaded_gradients",
        };
        let march_blend = if options.compositing == Compositing::XRay {
            blend::attenuate()
        } else {
            blend::under()
        };
        Ok(Passes {
            entry: build(
                "raycast/box.vert",
                variant("entry"),
                &positions,
                blend::replace(),
                None,
            )?,
            rays: build(
                "raycast/box.vert",
                variant("rays"),
                &ray_outputs,
                blend::replace(),
                None,
            )?,
            march: build(
                "common/fullscreen.vert",
                variant(march_variant),
                &accumulation,
                march_blend,
                depth(true, false, vk::CompareOp::LESS),
            )?,
            check: build(
                "common/fullscreen.vert",
                variant("check"),
                &[],
                blend::replace(),
                depth(true, true, vk::CompareOp::ALWAYS),
            )?,
            resolve: build(
                "common/fullscreen.vert",
                variant("resolve"),
                &target_formats,
                composite_blend(options.compositing),
                None,
            )?,
        })
    }
}

impl Renderer for MultipassRaycaster {
    fn method(&self) -> Method {
        Method::RaycastMultipass
    }

    fn target(&self) -> &TargetDesc {
        &self.target
    }

    forward_derived_updates!();

    /// Writes the frame's uniforms and decides the number of marching passes (enough for the
    /// longest path through the box, its diagonal).
    unsafe fn prepare(
        &mut self,
        frame_index: usize,
        settings: &FrameSettings,
    ) -> Result<FramePlan> {
        // SAFETY: the caller's promise: the slot's previous submission completed.
        unsafe { self.slots.completed(frame_index) };
        let uniforms = cast_uniforms(
            (&self.geometry, &self.target),
            &self.options,
            settings,
            None,
        )?;
        self.bindings.write_uniforms(frame_index, &uniforms)?;
        let diagonal = 2.0 * self.geometry.half_extent.length();
        let span = f64::from(self.steps_per_pass) * settings.ray_step(self.geometry.half_extent)?;
        let passes = (diagonal / span).ceil().clamp(1.0, 1e6) as u32;
        self.pass_counts.set(frame_index, passes)?;
        Ok(FramePlan {
            slices: None,
            passes: Some(passes),
        })
    }

    /// Entry and ray textures, marching and check passes into the accumulation, then its
    /// composite over `target`.
    unsafe fn cmd_record(
        &self,
        cmd: vk::CommandBuffer,
        frame_index: usize,
        (target, marks): (&TargetView, Option<&PassMarks>),
        recording: Recording,
    ) -> Result<()> {
        let passes =
            self.pass_counts
                .for_recording(frame_index, (&self.target, target), recording)?;
        // SAFETY: upheld by the caller.
        unsafe {
            let set = if recording.before_last_pass() {
                self.cmd_before_resolve(cmd, (frame_index, passes), target, marks)?
            } else {
                self.bindings.set(frame_index)?
            };
            if !self.geometry.transparent() {
                recording.cmd_last_pass(self.ctx.device(), cmd, target, (marks, "resolve"), || {
                    self.cmd_resolve(cmd, set, target)
                });
            }
        }
        Ok(())
    }

    /// New entry, ray, start, accumulation and depth images of `extent`; the frames' sets
    /// are pointed at them as each is next recorded.
    fn resize(&mut self, extent: vk::Extent2D) -> Result<()> {
        let target = self.target.resized(&self.ctx, extent)?;
        let images = Images::new(&self.ctx, extent, self.options.framebuffer)?;
        images.bind(
            &self.bindings,
            &self.sampler,
            SharedBindings::write_image_later,
        );
        self.images = images;
        self.target = target;
        self.pass_counts.clear();
        Ok(())
    }
}

/// The caster's images of the target's size: the rays' entries, directions and starts, the
/// accumulation, and the depth that marks finished rays.
struct Images {
    entry: Image,
    rays: Image,
    starts: Image,
    accumulated: Image,
    depth: Image,
}

impl Images {
    fn new(ctx: &Context, extent: vk::Extent2D, framebuffer: TargetFormat) -> Result<Self> {
        let size = [extent.width, extent.height];
        let color = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED;
        let image = |format, name| {
            let desc = ImageDesc::new_2d(format, size).usage(color);
            Image::new(ctx, desc.role(Role::IntermediateTarget), name)
        };
        Ok(Self {
            entry: image(POSITION_FORMAT, "multipass entry")?,
            rays: image(POSITION_FORMAT, "multipass rays")?,
            starts: image(POSITION_FORMAT, "multipass starts")?,
            accumulated: image(framebuffer.vk(), "multipass accumulation")?,
            depth: Image::new(
                ctx,
                ImageDesc::new_2d(DEPTH_FORMAT, size)
                    .usage(vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT)
                    .role(Role::IntermediateTarget),
                "multipass depth",
            )?,
        })
    }

    /// Points the sampled bindings ([`OWN_BINDINGS`]) at the images through `write`: at once
    /// ([`SharedBindings::write_image`]) or as each frame is next recorded.
    fn bind(
        &self,
        bindings: &SharedBindings,
        sampler: &Sampler,
        write: impl Fn(&SharedBindings, u32, vk::ImageView, vk::Sampler, vk::ImageLayout),
    ) {
        let read = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        let images = [&self.entry, &self.rays, &self.starts, &self.accumulated];
        for ((binding, _), image) in OWN_BINDINGS.iter().zip(images) {
            write(bindings, *binding, image.view(), sampler.raw(), read);
        }
    }
}

/// One frame's passes of the multi-pass caster: each renders into its attachments with one
/// pipeline and the frame's descriptor sets, and is marked for the host's timing.
struct PassRecorder<'a, 'm> {
    device: &'a ash::Device,
    cmd: vk::CommandBuffer,
    extent: vk::Extent2D,
    sets: &'a [vk::DescriptorSet],
    marks: Option<&'a PassMarks<'m>>,
}

impl PassRecorder<'_, '_> {
    /// Renders into `colours` (and `depth`) with `pipeline` and its push constants, `vertices`
    /// vertices, marked as `name`.
    ///
    /// # Safety
    /// `cmd` is recording outside a rendering scope; the views and the pipeline are valid and
    /// in the layouts the pass needs.
    unsafe fn draw(
        &self,
        colours: &[(vk::ImageView, Load)],
        depth: Option<(vk::ImageView, Option<f32>)>,
        (pipeline, push): (&Pipeline, Option<&MultipassPush>),
        vertices: u32,
        name: &'static str,
    ) {
        let (device, cmd) = (self.device, self.cmd);
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_begin_rendering(device, cmd, self.extent, colours, depth);
            pipeline.bind(cmd, self.sets);
            if let Some(push) = push {
                pipeline.push_constants(cmd, push);
            }
            device.cmd_draw(cmd, vertices, 1, 0, 0);
            device.cmd_end_rendering(cmd);
            end_pass(self.marks, cmd, name);
        }
    }
}

impl MultipassRaycaster {
    /// What a frame records before its resolve, outside a rendering scope: what follows a
    /// replaced table, the frame's bindings, the entry barrier, the faces and the marching
    /// passes. Returns the frame's set.
    ///
    /// # Safety
    /// As [`Renderer::cmd_draw`].
    unsafe fn cmd_before_resolve(
        &self,
        cmd: vk::CommandBuffer,
        (frame_index, passes): (usize, u32),
        target: &TargetView,
        marks: Option<&PassMarks>,
    ) -> Result<vk::DescriptorSet> {
        // SAFETY: as this call's: outside a rendering scope, after the table's update.
        let set = unsafe {
            self.bindings
                .cmd_enter_frame(cmd, frame_index, target, (&self.slots, self))
        }?;
        let device = self.ctx.device();
        let sets = [set];
        let recorder = PassRecorder {
            device,
            cmd,
            extent: self.target.extent,
            sets: &sets,
            marks,
        };
        // SAFETY: upheld by the caller; every image but `target` is this caster's own.
        unsafe {
            cmd_enter_target(device, cmd, target);
            // A transfer function without opacity adds nothing anywhere: no pass runs, and the
            // target keeps what it holds (this caster's own images are rewritten whole by
            // the next frame that draws).
            if !self.geometry.transparent() {
                self.cmd_faces(&recorder);
                self.cmd_march(&recorder, passes);
            }
        }
        Ok(set)
    }

    /// The accumulation composited onto `target`'s region, in a scope on it.
    ///
    /// # Safety
    /// `cmd` records inside a scope on `target`, after [`Self::cmd_before_resolve`].
    unsafe fn cmd_resolve(
        &self,
        cmd: vk::CommandBuffer,
        set: vk::DescriptorSet,
        target: &TargetView,
    ) {
        let device = self.ctx.device();
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_set_region(device, cmd, target);
            self.passes.resolve.bind(cmd, &[set]);
            device.cmd_draw(cmd, 3, 1, 0, 0);
        }
    }

    /// The box's faces into the entry texture, then the rays' directions and starts from it,
    /// each left for the marching passes to sample.
    ///
    /// # Safety
    /// As [`Renderer::cmd_draw`]'s: `recorder.cmd` records this caster's frame.
    unsafe fn cmd_faces(&self, recorder: &PassRecorder<'_, '_>) {
        let (device, cmd) = (recorder.device, recorder.cmd);
        let clear = Load::Clear([0.0; 4]);
        // SAFETY: upheld by the caller; the images are this caster's own.
        unsafe {
            cmd_image_barriers(
                device,
                cmd,
                &[
                    image_barrier(
                        self.images.entry.raw(),
                        Access::Reused,
                        Access::ColorAttachment,
                    ),
                    image_barrier(
                        self.images.rays.raw(),
                        Access::Reused,
                        Access::ColorAttachment,
                    ),
                    image_barrier(
                        self.images.starts.raw(),
                        Access::Reused,
                        Access::ColorAttachment,
                    ),
                    image_barrier(
                        self.images.accumulated.raw(),
                        Access::Reused,
                        Access::ColorAttachment,
                    ),
                    image_barrier_aspect(
                        self.images.depth.raw(),
                        vk::ImageAspectFlags::DEPTH,
                        Access::Reused,
                        Access::DepthAttachment,
                    ),
                ],
            );
            recorder.draw(
                &[(self.images.entry.view(), clear)],
                None,
                (&self.passes.entry, None),
                36,
                "entry",
            );
            cmd_image_barrier(
                device,
                cmd,
                self.images.entry.raw(),
                (Access::ColorAttachment, Access::FragmentSampled),
            );
            recorder.draw(
                &[
                    (self.images.rays.view(), clear),
                    (self.images.starts.view(), clear),
                ],
                None,
                (&self.passes.rays, None),
                36,
                "rays",
            );
            cmd_image_barriers(
                device,
                cmd,
                &[
                    image_barrier(
                        self.images.rays.raw(),
                        Access::ColorAttachment,
                        Access::FragmentSampled,
                    ),
                    image_barrier(
                        self.images.starts.raw(),
                        Access::ColorAttachment,
                        Access::FragmentSampled,
                    ),
                ],
            );
        }
    }

    /// `passes` marching passes of `steps_per_pass` steps into the accumulation, each but the
    /// last followed by the check pass that marks finished rays in the depth buffer (the
    /// next pass's early depth test skips them).
    ///
    /// # Safety
    /// As [`Renderer::cmd_draw`]'s, after [`Self::cmd_faces`].
    unsafe fn cmd_march(&self, recorder: &PassRecorder<'_, '_>, passes: u32) {
        let (device, cmd) = (recorder.device, recorder.cmd);
        // Between marching and check passes: the accumulation changes hands, depth stays.
        let between_passes = |from, to| {
            [
                image_barrier(self.images.accumulated.raw(), from, to),
                image_barrier_aspect(
                    self.images.depth.raw(),
                    vk::ImageAspectFlags::DEPTH,
                    Access::DepthAttachment,
                    Access::DepthAttachment,
                ),
            ]
        };
        // SAFETY: upheld by the caller; the images are this caster's own.
        unsafe {
            for index in 0..passes {
                let push = MultipassPush {
                    pass_index: index,
                    steps_per_pass: self.steps_per_pass,
                };
                let first = index == 0;
                let load = if first {
                    Load::Clear([0.0; 4])
                } else {
                    Load::Keep
                };
                recorder.draw(
                    &[(self.images.accumulated.view(), load)],
                    Some((self.images.depth.view(), first.then_some(1.0))),
                    (&self.passes.march, Some(&push)),
                    3,
                    "march",
                );
                cmd_image_barriers(
                    device,
                    cmd,
                    &between_passes(Access::ColorAttachment, Access::FragmentSampled),
                );
                if index + 1 == passes {
                    break;
                }
                recorder.draw(
                    &[],
                    Some((self.images.depth.view(), None)),
                    (&self.passes.check, Some(&push)),
                    3,
                    "check",
                );
                cmd_image_barriers(
                    device,
                    cmd,
                    &between_passes(Access::FragmentSampled, Access::ColorAttachment),
                );
            }
        }
    }
}

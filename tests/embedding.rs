//! Embedding: a host creates its own instance, device, queue and allocator, lends them to the
//! library, renders with them, and keeps using (and finally destroys) them itself.

mod common;

use std::ffi::c_void;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use ash::vk;
use dvr::camera::{Camera, Projection};
use dvr::headless::offscreen::render_frame;
use dvr::model::Compositing;
use dvr::model::Sampling;
use dvr::render::slicing::{Slice3d, SliceOptions};
use dvr::render::{FrameSettings, Renderer, TargetView};
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::transfer::TransferFunction;
use dvr::volume::synthetic::{generate, Synthetic};
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::vulkan::{Context, DeviceFeatures, HostHandles};
use glam::DVec3;
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};

static HOST_ERRORS: AtomicU64 = AtomicU64::new(0);

unsafe extern "system" fn count_errors(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _user: *mut c_void,
) -> vk::Bool32 {
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        HOST_ERRORS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the loader passes valid callback data.
        let message = unsafe { std::ffi::CStr::from_ptr((*data).p_message) };
        eprintln!("[host validation error] {}", message.to_string_lossy());
    }
    vk::FALSE
}

#[test]
fn a_host_lends_its_device_and_keeps_it() {
    // SAFETY: plain host-side Vulkan setup and teardown, in order.
    unsafe {
        let entry = ash::Entry::load().expect("loader");
        let layers = [c"VK_LAYER_KHRONOS_validation".as_ptr()];
        let extensions = [ash::ext::debug_utils::NAME.as_ptr()];
        let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_3);
        let instance = entry
            .create_instance(
                &vk::InstanceCreateInfo::default()
                    .application_info(&app)
                    .enabled_layer_names(&layers)
                    .enabled_extension_names(&extensions),
                None,
            )
            .expect("host instance");
        let debug = ash::ext::debug_utils::Instance::new(&entry, &instance);
        let messenger = debug
            .create_debug_utils_messenger(
                &vk::DebugUtilsMessengerCreateInfoEXT::default()
                    .message_severity(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
                    .message_type(vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION)
                    .pfn_user_callback(Some(count_errors)),
                None,
            )
            .expect("messenger");
        let physical = instance.enumerate_physical_devices().expect("devices")[0];
        let family = instance
            .get_physical_device_queue_family_properties(physical)
            .iter()
            .position(|f| f.queue_flags.contains(vk::QueueFlags::GRAPHICS))
            .expect("graphics family") as u32;
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let mut features13 = vk::PhysicalDeviceVulkan13Features::default()
            .dynamic_rendering(true)
            .synchronization2(true)
            .maintenance4(true);
        let device = instance
            .create_device(
                physical,
                &vk::DeviceCreateInfo::default()
                    .queue_create_infos(&queues)
                    .push_next(&mut features13),
                None,
            )
            .expect("host device");
        let queue = device.get_device_queue(family, 0);
        let allocator = Arc::new(Mutex::new(
            Allocator::new(&AllocatorCreateDesc {
                instance: instance.clone(),
                device: device.clone(),
                physical_device: physical,
                debug_settings: Default::default(),
                buffer_device_address: false,
                allocation_sizes: Default::default(),
            })
            .expect("host allocator"),
        ));
        let handles = |enabled_features| HostHandles {
            entry: entry.clone(),
            instance: instance.clone(),
            physical_device: physical,
            device: device.clone(),
            queue_family_index: family,
            queue,
            allocator: Some(allocator.clone()),
            debug_utils_enabled: true,
            enabled_features,
            pipeline_cache: vk::PipelineCache::null(),
        };
        // A host that says it left a required feature off is refused, before anything is made.
        let without_sync2 = DeviceFeatures {
            synchronization2: false,
            ..DeviceFeatures::of_vulkan13(&features13)
        };
        match Context::from_host(handles(without_sync2)) {
            Err(dvr::Error::Missing { name, .. }) => assert_eq!(name, "synchronization2"),
            other => panic!("expected a missing-feature error, got {other:?}"),
        }
        assert_eq!(
            DeviceFeatures::of_vulkan13(&dvr::vulkan::required_device_features().vulkan13()),
            DeviceFeatures::REQUIRED
        );
        {
            let ctx = Context::from_host(handles(DeviceFeatures::of_vulkan13(&features13)))
                .expect("borrowed context");
            let volume = generate(Synthetic::Sphere, [24, 24, 24]).expect("sphere");
            let tf = warm_ramp();
            let texture =
                VolumeTexture::upload(&ctx, &volume, UploadOptions::default()).expect("upload");
            let table = TransferTexture::new(&ctx, &tf, table_size_for(&ctx)).expect("table");
            let target = RenderTarget::new(&ctx, 32, 32, TargetFormat::Rgba16F).expect("target");
            let mut slicer = Slice3d::new(
                &ctx,
                (&texture, &table),
                SliceOptions {
                    compositing: Compositing::Under,
                    framebuffer: TargetFormat::Rgba16F,
                    shading: None,
                    classify: dvr::render::Classify::Post,
                },
                &target.desc(),
            )
            .expect("slicer");
            // No frame of this renderer was recorded before.
            slicer
                .prepare(
                    0,
                    &FrameSettings::new(
                        &Camera {
                            eye: DVec3::new(0.0, 0.0, 2.0),
                            target: DVec3::ZERO,
                            up: DVec3::Y,
                            projection: Projection::Perspective { fov_y: 40.0 },
                            width: 32,
                            height: 32,
                        },
                        Sampling::Step(1.0 / 128.0),
                    ),
                )
                .expect("prepare");
            // The textures outlive the call and the target matches the renderer.
            let image = render_frame(&ctx, &slicer, &target, [0.0; 3])
                .expect("render")
                .image;
            let centre = image.get(16, 16);
            assert!(centre[3] > 0.5, "the sphere covers the centre: {centre:?}");
        }
        // A host on another binding lends the same handles as raw values; the library loads
        // its own function tables for them and makes its own allocator.
        {
            use ash::vk::Handle;
            let raw = dvr::vulkan::RawHostHandles {
                get_instance_proc_addr: entry.static_fn().get_instance_proc_addr,
                instance: instance.handle().as_raw(),
                physical_device: physical.as_raw(),
                device: device.handle().as_raw(),
                enabled_features: DeviceFeatures::of_vulkan13(&features13),
                queue_family_index: family,
                queue: queue.as_raw(),
                debug_utils_enabled: true,
                pipeline_cache: 0,
            };
            let ctx = Context::from_host(HostHandles::from_raw(raw)).expect("raw context");
            let setup = sphere_setup(&ctx, 16, &warm_ramp());
            let target = RenderTarget::new(&ctx, 24, 24, TargetFormat::Rgba32F).expect("target");
            let image = rendered_apart(
                &ctx,
                dvr::model::Method::Raycast,
                &plain_inputs(&setup, &target.desc()),
                &FrameSettings::new(&off_axis(24), Sampling::Step(1.0 / 64.0)),
            );
            assert!(image.get(12, 12)[3] > 0.3, "rendered through raw handles");
        }
        // Everything the library made is gone, everything it borrowed still works.
        let buffer = device
            .create_buffer(
                &vk::BufferCreateInfo::default()
                    .size(64)
                    .usage(vk::BufferUsageFlags::UNIFORM_BUFFER),
                None,
            )
            .expect("the host's device still works");
        device.destroy_buffer(buffer, None);
        assert_eq!(
            Arc::strong_count(&allocator),
            1,
            "the library let go of the host's allocator"
        );
        drop(allocator);
        device.device_wait_idle().expect("idle");
        device.destroy_device(None);
        debug.destroy_debug_utils_messenger(messenger, None);
        instance.destroy_instance(None);
        assert_eq!(HOST_ERRORS.load(Ordering::Relaxed), 0, "validation errors");
    }
}

// The example host engine, compiled into this test so the test drives the code users copy.
#[path = "../examples/host.rs"]
#[allow(dead_code)]
mod host;

/// examples/host.rs, a host with its own device, images, meshes, 2 or 3 frames in flight and
/// a transfer-function update every 10 frames for 30 frames, renders what `dvr render`
/// renders in each of its colour formats, and close to the CPU reference.
#[test]
fn the_example_host_matches_dvr_render_and_the_reference() {
    use host::HostFormat;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/embed.toml");
    let scene = dvr::scene::Scene::load(&path).expect("scene");
    let volume = scene.load_volume().expect("volume");
    let ctx = common::context();
    let rendered = dvr::headless::render_scene(Some(&ctx), &scene, &volume).expect("dvr render");
    let mut reference_scene = scene.clone();
    reference_scene.render.method = dvr::model::Method::Reference;
    let reference =
        dvr::headless::render_scene(None, &reference_scene, &volume).expect("reference");
    let eight_bit = |image: &dvr::output::FloatImage| dvr::output::FloatImage {
        pixels: image
            .pixels
            .iter()
            .map(|p| {
                let c = |x: f32| f32::from(dvr::output::encode_unorm8(x)) / 255.0;
                [c(p[0]), c(p[1]), c(p[2]), 1.0]
            })
            .collect(),
        ..image.clone()
    };
    // What each target's storage rounds: the host's clear colour and meshes, then the blend
    // over them (read, blended, stored again).
    // - UNORM8: a step of 1/255 each time (lavapipe blends in 8 bits), and the PNG's rounding
    //   of dvr's float image once: a pixel may differ by two steps, the image by one RMSE.
    // - SFLOAT16: half a unit in the last place each time, at most 2.4e-4 below 1 (2^-12):
    //   two of them, with margin, 1e-3 on a pixel and 5e-4 RMSE.
    // - sRGB8: a code step is at most 2.27/255 in linear (at 1, where the curve is steepest),
    //   so two roundings by half a step each and the PNG's half step: 2.5 of them at most.
    let bounds = |threshold: f64, rmse: f64| common::Bounds {
        threshold,
        max_failing_pixels: 0,
        rmse,
        alpha: false,
    };
    let formats = [
        (HostFormat::Bgra8, 2, bounds(2.5 / 255.0, 1.0 / 255.0)),
        (HostFormat::Rgba16f, 3, bounds(1e-3, 5e-4)),
        (
            HostFormat::Srgb8,
            3,
            bounds(2.5 * 2.27 / 255.0, 1.0 / 255.0),
        ),
    ];
    for (format, frames_in_flight, bound) in formats {
        let name = format!("{format:?}").to_lowercase();
        let output = host::run(
            &path,
            &host::RunOptions {
                frames: 30,
                tf_every: Some(10),
                format,
                frames_in_flight,
            },
        )
        .expect("the example host renders");
        assert_eq!(output.validation_errors, 0, "{name}: validation errors");
        let image = output.image();
        let expected = match format {
            HostFormat::Rgba16f => rendered.image.clone(),
            _ => eight_bit(&rendered.image),
        };
        common::assert_images_close(
            &format!("host-{name}-vs-dvr-render"),
            &image,
            &expected,
            &bound,
        );
        // Against the reference: slicing's error on this scene (about 1e-4) and the host's
        // roundings as above; a few pixels on mesh edges may fall either side.
        common::assert_images_close(
            &format!("host-{name}-vs-reference"),
            &image,
            &reference.image,
            &common::Bounds {
                threshold: bound.threshold + 0.5 / 255.0,
                max_failing_pixels: 6,
                ..bound
            },
        );
    }
    ctx.wait_idle().expect("idle");
    assert_eq!(ctx.validation_errors(), 0);
}

/// The depth half of docs/EMBEDDING.md's synchronisation contract, where the layer can see it:
/// renderers sample the host's depth through a descriptor, which synchronization validation
/// tracks. A host whose barrier after writing depth does not reach fragment-shader sampled
/// reads is reported; with the barrier the contract asks for, nothing is.
#[test]
fn a_host_depth_write_without_the_contracts_barrier_is_a_reported_hazard() {
    use dvr::render::raycast::{CastOptions, Raycaster};
    use dvr::render::{DepthView, TargetDesc};
    use dvr::vulkan::{Image, ImageDesc};

    let ctx = common::context();
    let setup = sphere_setup(&ctx, 16, &warm_ramp());
    let target = RenderTarget::new(&ctx, 16, 16, TargetFormat::Rgba16F).expect("target");
    let depth_format = vk::Format::D32_SFLOAT;
    let depth = Image::new(
        &ctx,
        ImageDesc::new_2d(depth_format, [16, 16]).usage(
            vk::ImageUsageFlags::SAMPLED
                | vk::ImageUsageFlags::TRANSFER_DST
                | vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        ),
        "host depth",
    )
    .expect("depth");
    let desc = TargetDesc {
        depth_format: Some(depth_format),
        ..target.desc()
    };
    let options = CastOptions {
        compositing: Compositing::Under,
        framebuffer: TargetFormat::Rgba16F,
        shading: None,
        empty_space_skipping: false,
        classify: dvr::render::Classify::Post,
    };
    let mut caster =
        Raycaster::new(&ctx, (&setup.texture, &setup.table), options, &desc).expect("caster");
    let camera = Camera {
        eye: DVec3::new(0.0, 0.0, 2.0),
        target: DVec3::ZERO,
        up: DVec3::Y,
        projection: Projection::Perspective { fov_y: 40.0 },
        width: 16,
        height: 16,
    };
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        caster
            .prepare(0, &FrameSettings::new(&camera, Sampling::Step(1.0 / 64.0)))
            .expect("prepare")
    };
    let declared = DepthView::read_only(depth.view(), depth_format, depth.usage());
    let view = TargetView {
        depth: Some(declared),
        ..target.view()
    };
    // What the layer cannot check here is refused in one line: a depth the renderers cannot
    // sample (no SAMPLED usage), of another format, or in a layout they cannot read.
    for (wrong, says) in [
        (
            DepthView {
                usage: vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
                ..declared
            },
            "without SAMPLED",
        ),
        (
            DepthView {
                format: vk::Format::D16_UNORM,
                ..declared
            },
            "the renderer was made for D32_SFLOAT",
        ),
        (
            DepthView {
                layout: vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
                ..declared
            },
            "read-only depth layout",
        ),
    ] {
        let refused = ctx.submit_and_wait(|cmd| {
            let wrong_view = TargetView {
                depth: Some(wrong),
                ..view
            };
            // SAFETY: refused before anything is recorded.
            unsafe { caster.cmd_draw(cmd, 0, &wrong_view, None) }
        });
        let message = refused.expect_err("refused").to_string();
        assert!(
            message.contains(says) && !message.contains('\n'),
            "{message}"
        );
    }
    let range = vk::ImageSubresourceRange::default()
        .aspect_mask(vk::ImageAspectFlags::DEPTH)
        .level_count(1)
        .layer_count(1);
    // The host clears its depth by a transfer, then hands it over with a barrier whose second
    // scope is `reader` (the contract: fragment-shader sampled reads).
    let frame = |reader: vk::PipelineStageFlags2| {
        ctx.submit_and_wait(|cmd| {
            let device = ctx.device();
            let to_transfer = vk::ImageMemoryBarrier2::default()
                .image(depth.raw())
                .subresource_range(range)
                .src_stage_mask(vk::PipelineStageFlags2::FRAGMENT_SHADER)
                .dst_stage_mask(vk::PipelineStageFlags2::CLEAR)
                .dst_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
                .old_layout(vk::ImageLayout::UNDEFINED)
                .new_layout(vk::ImageLayout::TRANSFER_DST_OPTIMAL);
            let to_renderer = vk::ImageMemoryBarrier2::default()
                .image(depth.raw())
                .subresource_range(range)
                .src_stage_mask(vk::PipelineStageFlags2::CLEAR)
                .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
                .dst_stage_mask(reader)
                .dst_access_mask(vk::AccessFlags2::SHADER_SAMPLED_READ)
                .old_layout(vk::ImageLayout::TRANSFER_DST_OPTIMAL)
                .new_layout(vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL);
            // SAFETY: `cmd` is recording; every image outlives the wait.
            unsafe {
                device.cmd_pipeline_barrier2(
                    cmd,
                    &vk::DependencyInfo::default().image_memory_barriers(&[to_transfer]),
                );
                device.cmd_clear_depth_stencil_image(
                    cmd,
                    depth.raw(),
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &vk::ClearDepthStencilValue {
                        depth: 0.0,
                        stencil: 0,
                    },
                    &[range],
                );
                device.cmd_pipeline_barrier2(
                    cmd,
                    &vk::DependencyInfo::default().image_memory_barriers(&[to_renderer]),
                );
                dvr::headless::offscreen::cmd_clear_target(device, cmd, &view, [0.0; 3]);
                caster.cmd_draw(cmd, 0, &view, None)
            }
        })
        .expect("frame");
        ctx.wait_idle().expect("idle");
        ctx.validation_errors()
    };
    assert_eq!(
        frame(vk::PipelineStageFlags2::FRAGMENT_SHADER),
        0,
        "as the contract asks"
    );
    let after_wrong_barrier = frame(vk::PipelineStageFlags2::COMPUTE_SHADER);
    assert!(
        after_wrong_barrier > 0,
        "a barrier that stops short of fragment-shader reads must be reported"
    );
}

/// The method table says what each renderer accepts, and the renderers agree: every GPU
/// method builds for each compositing mode and classification its row lists, and refuses the
/// rest (half-angle slicing's pre-integration, multi-pass ray casting's extrema).
#[test]
fn each_method_builds_what_its_row_supports_and_refuses_the_rest() {
    use dvr::model::{Classification, Method, ShadowLight};
    use dvr::render::methods::MethodInputs;
    use dvr::render::Classify;

    let ctx = common::context();
    let setup = sphere_setup(&ctx, 8, &warm_ramp());
    let target = RenderTarget::new(&ctx, 8, 8, TargetFormat::Rgba32F).expect("target");
    let light = ShadowLight {
        light_dir: -DVec3::Y,
        color: DVec3::ONE,
        ambient: 0.2,
    };
    for method in Method::ALL.into_iter().filter(|m| m.row().runs_on_gpu()) {
        let row = method.row();
        for compositing in Compositing::ALL {
            for classification in [Classification::Post, Classification::PreIntegrated] {
                let classify = match classification {
                    Classification::PreIntegrated => Classify::PreIntegrated { segment: 0.01 },
                    _ => Classify::Post,
                };
                let inputs = MethodInputs {
                    textures: (&setup.texture, &setup.table),
                    target: &target.desc(),
                    compositing,
                    framebuffer: TargetFormat::Rgba32F,
                    shading: None,
                    classify,
                    empty_space_skipping: false,
                    stack_correction: false,
                    light: Some((
                        light,
                        vk::Extent2D {
                            width: 8,
                            height: 8,
                        },
                    )),
                };
                // An extremum has no segments to pre-integrate on any method.
                let extremum_integral =
                    classification == Classification::PreIntegrated && compositing.is_extremum();
                let supported = row.supports.compositing.contains(&compositing)
                    && row.classifies(classification)
                    && !extremum_integral;
                let built = row.build(&ctx, &inputs);
                assert_eq!(
                    built.is_ok(),
                    supported,
                    "{method} {compositing} {classification:?}: {:?}",
                    built.err()
                );
            }
        }
    }
    assert_eq!(ctx.validation_errors(), 0);
}

/// A ramp from transparent black to a warm orange of opacity 0.2 per 1/256 box units.
fn warm_ramp() -> TransferFunction {
    TransferFunction::from_rows(
        &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.2]],
        1.0 / 256.0,
    )
    .expect("tf")
}

/// The synthetic sphere of `side`³ voxels, uploaded with `tf`'s table.
fn sphere_setup(ctx: &Context, side: u32, tf: &TransferFunction) -> common::Setup {
    let volume = generate(Synthetic::Sphere, [side; 3]).expect("sphere");
    common::setup(ctx, volume, tf)
}

/// Unshaded, post-classified `under` into `desc`.
fn plain_inputs<'a>(
    setup: &'a common::Setup,
    desc: &'a dvr::render::TargetDesc,
) -> dvr::render::methods::MethodInputs<'a> {
    dvr::render::methods::MethodInputs {
        textures: (&setup.texture, &setup.table),
        target: desc,
        compositing: Compositing::Under,
        framebuffer: TargetFormat::Rgba32F,
        shading: None,
        classify: dvr::render::Classify::Post,
        empty_space_skipping: false,
        stack_correction: false,
        light: None,
    }
}

/// `method`'s image of `inputs` rendered headless by a renderer of its own, into a target of
/// `desc`'s size.
fn rendered_apart(
    ctx: &Context,
    method: dvr::model::Method,
    inputs: &dvr::render::methods::MethodInputs<'_>,
    settings: &FrameSettings,
) -> dvr::output::FloatImage {
    let mut renderer = method.row().build(ctx, inputs).expect("renderer");
    // SAFETY: nothing of this renderer was recorded before.
    unsafe { renderer.prepare(0, settings).expect("prepare") };
    let extent = inputs.target.extent;
    let target =
        RenderTarget::new(ctx, extent.width, extent.height, TargetFormat::Rgba32F).expect("target");
    // SAFETY: the textures and the target outlive the wait inside.
    unsafe {
        render_frame(ctx, &*renderer, &target, [0.0; 3])
            .expect("render")
            .image
    }
}

/// A `side`-pixel perspective view of the box from slightly off its z axis.
fn off_axis(side: u32) -> Camera {
    Camera {
        eye: DVec3::new(0.3, 0.4, 2.0),
        target: DVec3::ZERO,
        up: DVec3::Y,
        projection: Projection::Perspective { fov_y: 40.0 },
        width: side,
        height: side,
    }
}

/// The largest difference of two images, over pixels and channels.
fn largest_difference(a: &dvr::output::FloatImage, b: &dvr::output::FloatImage) -> f32 {
    a.pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..4).map(move |c| (p[c] - q[c]).abs()))
        .fold(0.0f32, f32::max)
}

/// A host's frame on the library's own context: its command pool, one command buffer and a
/// fence, submitted to the context's queue as a host submits its frames.
struct HostFrame {
    ctx: Context,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
}

impl HostFrame {
    fn new(ctx: &Context) -> Self {
        let device = ctx.device();
        // SAFETY: plain creation on the context's device.
        unsafe {
            let pool = device
                .create_command_pool(
                    &vk::CommandPoolCreateInfo::default()
                        .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER)
                        .queue_family_index(ctx.queue_family_index()),
                    None,
                )
                .expect("pool");
            let cmd = device
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(pool)
                        .command_buffer_count(1),
                )
                .expect("command buffer")[0];
            let fence = device
                .create_fence(&vk::FenceCreateInfo::default(), None)
                .expect("fence");
            Self {
                ctx: ctx.clone(),
                pool,
                cmd,
                fence,
            }
        }
    }

    /// Begins the frame: `target` made a colour attachment and cleared to transparent black.
    fn begin(&self, target: &RenderTarget) {
        use dvr::headless::offscreen::cmd_clear_target;
        use dvr::vulkan::barrier::cmd_image_barrier;
        use dvr::vulkan::Access;
        let device = self.ctx.device();
        let image = target.image().raw();
        // SAFETY: the buffer is not pending (each frame is waited for before the next); the
        // target outlives the frame.
        unsafe {
            device
                .begin_command_buffer(self.cmd, &vk::CommandBufferBeginInfo::default())
                .expect("begin");
            cmd_image_barrier(
                device,
                self.cmd,
                image,
                (Access::Reused, Access::ColorAttachment),
            );
            cmd_clear_target(device, self.cmd, &target.view(), [0.0; 3]);
        }
    }

    /// Records a frame of `renderer` in slot `slot` into `target`: `table` replaced by `tf`
    /// through `ring`'s slot, then the renderer prepared and drawn.
    ///
    /// # Safety
    /// The slot's previous frame has completed; the renderer was made with `table`, for
    /// `target`.
    unsafe fn record_updated_frame(
        &self,
        renderer: &mut dyn Renderer,
        slot: usize,
        settings: &FrameSettings,
        (table, ring, tf): (
            &mut TransferTexture,
            &mut dvr::vulkan::staging::StagingRing,
            &TransferFunction,
        ),
        target: &RenderTarget,
    ) {
        self.begin(target);
        // SAFETY: the frame records outside a rendering scope for the context's queue; the
        // rest is the caller's promise.
        unsafe {
            table.cmd_update(self.cmd, ring, slot, tf).expect("update");
            renderer.prepare(slot, settings).expect("prepare");
            renderer
                .cmd_draw(self.cmd, slot, &target.view(), None)
                .expect("draw");
        }
    }

    fn submit(&self) {
        let device = self.ctx.device();
        let buffers = [vk::CommandBufferSubmitInfo::default().command_buffer(self.cmd)];
        let submit = [vk::SubmitInfo2::default().command_buffer_infos(&buffers)];
        // SAFETY: the buffer is recording; the queue is locked against the library's use.
        unsafe {
            device.end_command_buffer(self.cmd).expect("end");
            self.ctx
                .with_queue(|queue| device.queue_submit2(queue, &submit, self.fence))
                .expect("queue")
                .expect("submit");
        }
    }

    fn wait(&self) {
        let device = self.ctx.device();
        // SAFETY: the fence was submitted with the frame.
        unsafe {
            device
                .wait_for_fences(&[self.fence], true, u64::MAX)
                .expect("wait");
            device.reset_fences(&[self.fence]).expect("reset");
        }
    }
}

impl Drop for HostFrame {
    fn drop(&mut self) {
        let device = self.ctx.device();
        // SAFETY: the frame was waited for.
        unsafe {
            device.destroy_fence(self.fence, None);
            device.destroy_command_pool(self.pool, None);
        }
    }
}

/// The misuses a host's safe calls could make of what a frame in flight uses, each harmless:
/// the volume, the transfer table and its staging ring dropped after the frame that uses them
/// is recorded and before it is submitted, and the renderer dropped there too (or after the
/// submission, before the frame completes). The frame still renders what it recorded, with no
/// validation error; what was dropped is destroyed once the host declares the frame complete.
/// (Without the deferral this test ends in SIGSEGV.) And textures dropped while their
/// renderer lives: it holds them, and draws on.
#[test]
fn what_a_frame_in_flight_uses_may_be_dropped_through_safe_calls() {
    use dvr::model::Method;
    use dvr::vulkan::Access;

    let ctx = common::context();
    let first = warm_ramp();
    let second = TransferFunction::from_rows(
        &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 0.2, 0.6, 1.0, 0.4]],
        1.0 / 256.0,
    )
    .expect("tf");
    let camera = off_axis(24);
    let settings = FrameSettings::new(&camera, Sampling::Step(1.0 / 64.0));
    let target = RenderTarget::new(&ctx, 24, 24, TargetFormat::Rgba32F).expect("target");
    let desc = dvr::render::TargetDesc {
        frames_in_flight: 2,
        ..target.desc()
    };
    let host = HostFrame::new(&ctx);
    for method in [Method::Slice3d, Method::Raycast] {
        for drop_renderer_after_submit in [false, true] {
            let mut setup = sphere_setup(&ctx, 16, &first);
            let mut ring = setup.table.staging_ring(&ctx, 2).expect("ring");
            let mut renderer = method
                .row()
                .build(&ctx, &plain_inputs(&setup, &desc))
                .expect("renderer");
            // SAFETY: slot 1 was never used, and the ring's slot 1 likewise.
            unsafe {
                host.record_updated_frame(
                    &mut *renderer,
                    1,
                    &settings,
                    (&mut setup.table, &mut ring, &second),
                    &target,
                )
            };
            // Recorded, not submitted: the textures and the ring go, and may the renderer.
            drop(setup);
            drop(ring);
            if !drop_renderer_after_submit {
                drop(renderer);
                host.submit();
            } else {
                host.submit();
                drop(renderer);
            }
            assert!(
                ctx.deferred_destructions() > 0,
                "{method}: what the frame uses waits for it"
            );
            host.wait();
            let image = target
                .read_back(&ctx, Access::ColorAttachment)
                .expect("read back");
            // SAFETY: the frame that recorded slot 1 was submitted and waited for.
            unsafe { ctx.frame_completed(1) };
            assert_eq!(
                ctx.deferred_destructions(),
                0,
                "{method}: destroyed once the frame completed"
            );
            // The same frame from objects that stay alive, rendered headless.
            let setup = sphere_setup(&ctx, 16, &second);
            let expected = rendered_apart(&ctx, method, &plain_inputs(&setup, &desc), &settings);
            let worst = largest_difference(&image, &expected);
            assert!(
                worst < 1e-5,
                "{method}: the frame in flight rendered what it recorded (off by {worst})"
            );
            assert!(image.get(12, 12)[3] > 0.3, "{method}: the sphere is drawn");
        }
        // The textures dropped while the renderer lives: it holds what it samples and goes on
        // drawing frames with them.
        let setup = sphere_setup(&ctx, 16, &first);
        let mut renderer = method
            .row()
            .build(&ctx, &plain_inputs(&setup, &desc))
            .expect("renderer");
        drop(setup);
        for slot in [0, 1, 0] {
            host.begin(&target);
            // SAFETY: as above; each frame was waited for before the next.
            unsafe {
                renderer.prepare(slot, &settings).expect("prepare");
                renderer
                    .cmd_draw(host.cmd, slot, &target.view(), None)
                    .expect("draw");
            }
            host.submit();
            host.wait();
        }
        let image = target
            .read_back(&ctx, Access::ColorAttachment)
            .expect("read back");
        assert!(
            image.get(12, 12)[3] > 0.3,
            "{method}: drawn from the held textures"
        );
        drop(renderer);
        // SAFETY: every frame was waited for.
        unsafe {
            ctx.frame_completed(0);
            ctx.frame_completed(1);
        }
        assert_eq!(ctx.deferred_destructions(), 0);
    }
    assert_eq!(ctx.validation_errors(), 0, "validation errors");
}

/// [`plain_inputs`] with `classify` and skipping.
fn inputs_with<'a>(
    setup: &'a common::Setup,
    desc: &'a dvr::render::TargetDesc,
    (classify, skipping): (dvr::render::Classify, bool),
) -> dvr::render::methods::MethodInputs<'a> {
    dvr::render::methods::MethodInputs {
        classify,
        empty_space_skipping: skipping,
        ..plain_inputs(setup, desc)
    }
}

/// One call updates the transfer function: a renderer that derives something from the table
/// (the classified volume of pre-interpolative classification, the empty-space flags, the
/// pre-integration table) notices the replacement by itself in its next `cmd_draw`, without
/// `cmd_transfer_changed`, and draws what a renderer made with the new function draws.
#[test]
fn renderers_follow_a_replaced_transfer_table_by_themselves() {
    use dvr::model::{ClassifiedFormat, Method};
    use dvr::render::Classify;
    use dvr::vulkan::Access;

    let ctx = common::context();
    let first = TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.5, 1.0, 0.5, 0.2, 0.0],
            [1.0, 1.0, 0.5, 0.2, 0.3],
        ],
        1.0 / 256.0,
    )
    .expect("tf");
    let second = TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.3, 0.2, 0.6, 1.0, 0.5],
            [1.0, 0.2, 0.6, 1.0, 0.5],
        ],
        1.0 / 256.0,
    )
    .expect("tf");
    let camera = off_axis(24);
    let settings = FrameSettings::new(&camera, Sampling::Step(1.0 / 64.0));
    let target = RenderTarget::new(&ctx, 24, 24, TargetFormat::Rgba32F).expect("target");
    let desc = target.desc();
    let host = HostFrame::new(&ctx);
    let cases = [
        (
            Method::Slice3d,
            Classify::Pre(ClassifiedFormat::Rgba16f),
            false,
        ),
        (
            Method::Raycast,
            Classify::Pre(ClassifiedFormat::Rgba16f),
            false,
        ),
        (Method::Raycast, Classify::Post, true),
        (
            Method::Slice2d,
            Classify::PreIntegrated {
                segment: 1.0 / 64.0,
            },
            false,
        ),
    ];
    for (method, classify, skipping) in cases {
        let mut setup = sphere_setup(&ctx, 16, &first);
        let mut ring = setup.table.staging_ring(&ctx, 1).expect("ring");
        let mut renderer = method
            .row()
            .build(&ctx, &inputs_with(&setup, &desc, (classify, skipping)))
            .expect("renderer");
        // SAFETY: no frame of slot 0 is in flight.
        unsafe {
            host.record_updated_frame(
                &mut *renderer,
                0,
                &settings,
                (&mut setup.table, &mut ring, &second),
                &target,
            )
        };
        host.submit();
        host.wait();
        let followed = target
            .read_back(&ctx, Access::ColorAttachment)
            .expect("read back");
        let fresh = sphere_setup(&ctx, 16, &second);
        let inputs = inputs_with(&fresh, &desc, (classify, skipping));
        let expected = rendered_apart(&ctx, method, &inputs, &settings);
        let worst = largest_difference(&followed, &expected);
        assert!(
            worst < 1e-5,
            "{method} {classify:?}: the replaced table is followed (off by {worst})"
        );
        let centre = followed.get(12, 12);
        // The first function is red, the second blue.
        assert!(
            centre[3] > 0.5 && centre[2] > 2.0 * centre[0],
            "{method} {classify:?}: the new colour, {centre:?}"
        );
    }
    assert_eq!(ctx.validation_errors(), 0, "validation errors");
}

/// A host's update builds the table on the GPU from the function's pieces: every entry equals
/// the CPU's (what `TransferTexture::new` uploads) within what the pass's f32 arithmetic
/// keeps (docs/MODEL.md §2, "Updating the table": values sums of non-negative products, a
/// few units in the last place, 2e-6 relative with margin), or for a half-float table one
/// unit in its last place (2^-10 relative at most: the GPU's rounding to half may differ); a
/// function of more pieces than the slot has room for is
/// built on the CPU, and equals it exactly.
#[test]
fn a_table_update_built_on_the_gpu_matches_the_cpu_table() {
    let ctx = common::context();
    let mut rng = common::Rng::new(27);
    let mut many: Vec<[f64; 5]> = (0..5000)
        .map(|_| {
            let opacity = rng.unit().powi(3);
            [rng.unit(), rng.unit(), rng.unit(), rng.unit(), opacity]
        })
        .collect();
    many.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let functions: [(&str, Vec<[f64; 5]>); 6] = [
        (
            "ramp",
            vec![[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.2]],
        ),
        (
            "steps, a = 1 and flat runs",
            vec![
                [0.1, 0.2, 0.2, 0.2, 0.0],
                [0.3, 1.0, 0.0, 0.0, 0.0],
                [0.3, 0.0, 1.0, 0.0, 0.7],
                [0.5, 0.0, 0.0, 1.0, 1.0],
                [0.5 + 1.0 / 16383.0, 1.0, 1.0, 1.0, 0.25],
                [0.9, 1.0, 1.0, 1.0, 0.25],
            ],
        ),
        (
            "tiny and nearly opaque",
            vec![
                [0.0, 0.3, 0.3, 0.3, 1e-9],
                [0.2, 0.5, 0.1, 0.9, 1e-4],
                [0.6, 2.5, 0.0, 0.1, 0.999_999],
                [0.61, 1.0, 1.0, 1.0, 0.29],
                [1.0, 1.0, 1.0, 1.0, 0.3],
            ],
        ),
        ("one point", vec![[0.4, 0.1, 0.8, 0.3, 0.05]]),
        (
            "segments narrower than an entry, around entries 3 of 7 and 8192 of 16384",
            vec![
                [0.5 - 1e-13, 0.0, 1.0, 0.0, 0.1],
                [0.5 + 1e-13, 1.0, 0.0, 0.5, 0.6],
                [8192.0 / 16383.0 - 1e-13, 0.2, 0.2, 0.2, 0.0],
                [8192.0 / 16383.0 + 1e-13, 1.0, 1.0, 1.0, 0.8],
            ],
        ),
        ("5000 points: built on the CPU", many),
    ];
    let blank = TransferFunction::from_rows(&[[0.0; 5]], 1.0 / 256.0).expect("tf");
    for (format, relative) in [
        (vk::Format::R32G32B32A32_SFLOAT, 2e-6f32),
        (vk::Format::R16G16B16A16_SFLOAT, 1.0 / 1024.0),
    ] {
        for size in [7, table_size_for(&ctx)] {
            for (name, rows) in &functions {
                let tf = TransferFunction::from_rows(rows, 1.0 / 256.0).expect("tf");
                let Ok(uploaded) = TransferTexture::with_format(&ctx, &tf, size, format) else {
                    println!("{format:?} is not filtered here: nothing to check");
                    continue;
                };
                let expected = uploaded.read_back(&ctx).expect("read back");
                let mut table =
                    TransferTexture::with_format(&ctx, &blank, size, format).expect("table");
                let mut ring = table.staging_ring(&ctx, 2).expect("ring");
                ctx.submit_and_wait(|cmd| {
                    // SAFETY: slot 1 has no frame in flight; the table and ring outlive the wait.
                    unsafe { table.cmd_update(cmd, &mut ring, 1, &tf) }
                })
                .expect("update");
                // SAFETY: the update was waited for.
                unsafe { ctx.frame_completed(1) };
                let built = table.read_back(&ctx).expect("read back");
                let bound = if rows.len() >= 4096 { 0.0 } else { relative };
                let worst = built
                    .iter()
                    .zip(&expected)
                    .enumerate()
                    .flat_map(|(i, (b, e))| (0..4).map(move |c| (i, c, b[c], e[c])))
                    .map(|(i, c, b, e)| ((b - e).abs() / e.abs().max(1e-30), i, c, b, e))
                    .max_by(|x, y| x.0.total_cmp(&y.0))
                    .expect("entries");
                println!("{format:?} {size} {name}: worst relative difference {worst:?}");
                assert!(
                    worst.0 <= bound,
                    "{format:?} {size} {name}: entry {} channel {} is {} on the GPU, {} on the CPU",
                    worst.1,
                    worst.2,
                    worst.3,
                    worst.4
                );
            }
        }
    }
    assert_eq!(ctx.validation_errors(), 0, "validation errors");
}

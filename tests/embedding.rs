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
            let tf = TransferFunction::from_rows(
                &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.2]],
                1.0 / 256.0,
            )
            .expect("tf");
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
#[path = "../examples/embed.rs"]
#[allow(dead_code)]
mod embed;

/// examples/embed.rs, a host with its own device, images, meshes, two frames in flight and a
/// transfer-function change recorded mid-way, renders what `dvr render` renders: within
/// 1/255 RMSE of its PNG (both round to 8 bits once), and close to the CPU reference.
#[test]
fn the_example_host_matches_dvr_render_and_the_reference() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/embed.toml");
    let output = embed::run(
        &path,
        &embed::RunOptions {
            frames: 6,
            tf_every: None,
        },
    )
    .expect("the example host renders");
    assert_eq!(output.validation_errors, 0, "validation errors in the host");
    let scene = dvr::scene::Scene::load(&path).expect("scene");
    let volume = scene.load_volume().expect("volume");
    let ctx = common::context();
    let rendered = dvr::headless::render_scene(Some(&ctx), &scene, &volume).expect("dvr render");
    let mut reference_scene = scene.clone();
    reference_scene.render.method = dvr::model::Method::Reference;
    let reference =
        dvr::headless::render_scene(None, &reference_scene, &volume).expect("reference");
    let host = output.image();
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
    // The host's 8-bit target rounds its clear colour and meshes, then the blend over them
    // (lavapipe blends UNORM8 in 8 bits), the PNG rounds the float image once: a pixel may
    // differ by two steps, the image by at most one step RMSE.
    common::assert_images_close(
        "embed-vs-dvr-render",
        &host,
        &eight_bit(&rendered.image),
        &common::Bounds {
            threshold: 2.5 / 255.0,
            max_failing_pixels: 0,
            rmse: 1.0 / 255.0,
            alpha: false,
        },
    );
    // Against the reference: slicing's error on this scene (about 1e-4) and the host's 8-bit
    // roundings as above; a few pixels on mesh edges may fall either side.
    common::assert_images_close(
        "embed-vs-reference",
        &host,
        &reference.image,
        &common::Bounds {
            threshold: 3.0 / 255.0,
            max_failing_pixels: 6,
            rmse: 1.0 / 255.0,
            alpha: false,
        },
    );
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
    let volume = generate(Synthetic::Sphere, [16, 16, 16]).expect("sphere");
    let tf = TransferFunction::from_rows(
        &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.2]],
        1.0 / 256.0,
    )
    .expect("tf");
    let setup = common::setup(&ctx, volume, &tf);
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
    caster
        .prepare(0, &FrameSettings::new(&camera, Sampling::Step(1.0 / 64.0)))
        .expect("prepare");
    let view = TargetView {
        depth: Some(DepthView {
            view: depth.view(),
            layout: vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
        }),
        ..target.view()
    };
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
    let volume = generate(Synthetic::Sphere, [8, 8, 8]).expect("sphere");
    let tf = TransferFunction::from_rows(
        &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.5, 0.2, 0.2]],
        1.0 / 256.0,
    )
    .expect("tf");
    let setup = common::setup(&ctx, volume, &tf);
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

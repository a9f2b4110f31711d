//! A complete minimal host engine with dvr inside its frame (docs/EMBEDDING.md).
//!
//! The engine owns everything a real one would: its instance (with the validation layer where
//! installed), device, queue and gpu-allocator; per frame in flight a colour image, a
//! reversed-Z depth image, a command buffer and a fence; and its own mesh pipeline (shaders
//! compiled here with shaderc, vertex buffers, depth test). Each frame it draws its meshes,
//! the `[[opaque]]` quads of `examples/scenes/embed.toml`, then records the volume through
//! dvr's public API, which composites over the engine's colour and stops at its depth. Every
//! `--tf-every` frames the transfer function changes (alternating between a recoloured one
//! and the scene's, the scene's last), recorded into the frame like everything else.
//!
//!     cargo run --release --example host -- OUT.png [--frames N] [--tf-every K]
//!         [--format bgra8|rgba16f|srgb8] [--frames-in-flight F] [--scene S]
//!
//! writes the last frame to OUT.png (linear 8-bit, as `dvr render` writes PNGs); it matches
//! `dvr render` of the scene (tests/embedding.rs runs 30 frames of each format). Defaults: 30
//! frames, an update every 10, `bgra8` (B8G8R8A8_UNORM, as swapchains usually are; `rgba16f`
//! is R16G16B16A16_SFLOAT, `srgb8` R8G8B8A8_SRGB), 2 frames in flight. A line per 100 frames
//! reports resident memory, the allocator's bytes and the CPU time of recording the volume and
//! of the table updates (tests/resources.rs holds the allocator flat). `--scene` renders
//! another scene file (any method) in the same engine.

use std::ffi::{c_void, CStr};
use std::path::Path;
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use dvr::ash::vk;
use dvr::gpu_allocator::vulkan::{
    Allocation, AllocationCreateDesc, AllocationScheme, Allocator, AllocatorCreateDesc,
};
use dvr::gpu_allocator::MemoryLocation;
use dvr::render::{FrameSettings, TargetDesc, TargetView};
use dvr::scene::Scene;
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::transfer::TransferFunction;
use dvr::view::View;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::vulkan::{required_device_features, Context, HostHandles};

const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;
/// The depth is drawn into and sampled by dvr.
const DEPTH_USAGE: vk::ImageUsageFlags = vk::ImageUsageFlags::from_raw(
    vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT.as_raw() | vk::ImageUsageFlags::SAMPLED.as_raw(),
);

/// The engine's colour formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HostFormat {
    /// B8G8R8A8_UNORM, as swapchains usually are.
    Bgra8,
    /// R16G16B16A16_SFLOAT, an HDR engine's.
    Rgba16f,
    /// R8G8B8A8_SRGB: blending in linear, stored sRGB-encoded.
    Srgb8,
}

impl HostFormat {
    pub fn vk(self) -> vk::Format {
        match self {
            Self::Bgra8 => vk::Format::B8G8R8A8_UNORM,
            Self::Rgba16f => vk::Format::R16G16B16A16_SFLOAT,
            Self::Srgb8 => vk::Format::R8G8B8A8_SRGB,
        }
    }

    fn texel_bytes(self) -> usize {
        match self {
            Self::Rgba16f => 8,
            _ => 4,
        }
    }

    /// A texel's linear RGB.
    fn decode(self, texel: &[u8]) -> [f32; 3] {
        match self {
            Self::Bgra8 => [texel[2], texel[1], texel[0]].map(|c| f32::from(c) / 255.0),
            Self::Srgb8 => [texel[0], texel[1], texel[2]].map(|c| {
                let x = f32::from(c) / 255.0;
                if x <= 0.04045 {
                    x / 12.92
                } else {
                    ((x + 0.055) / 1.055).powf(2.4)
                }
            }),
            Self::Rgba16f => std::array::from_fn(|c| {
                half::f16::from_le_bytes([texel[2 * c], texel[2 * c + 1]]).to_f32()
            }),
        }
    }
}

const MESH_VERTEX: &str = r#"#version 460
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 colour;
layout(location = 0) flat out vec3 frag_colour;
layout(push_constant) uniform Push { mat4 clip_from_world; } push;
void main() {
    frag_colour = colour;
    gl_Position = push.clip_from_world * vec4(position, 1.0);
}
"#;

const MESH_FRAGMENT: &str = r#"#version 460
layout(location = 0) flat in vec3 frag_colour;
layout(location = 0) out vec4 color;
void main() { color = vec4(frag_colour, 1.0); }
"#;

/// What a run rendered and measured.
pub struct Output {
    pub width: u32,
    pub height: u32,
    /// The last frame's linear RGB, decoded from the target's format.
    pub linear: Vec<[f32; 3]>,
    /// Errors the validation layer reported (when it is installed).
    pub validation_errors: u64,
    /// One line per 100 frames with `--tf-every`.
    pub report: Vec<String>,
    /// Memory after every 100th frame with `--tf-every`.
    pub memory: Vec<MemorySample>,
}

impl Output {
    /// The last frame as a float image (opaque).
    pub fn image(&self) -> dvr::output::FloatImage {
        dvr::output::FloatImage {
            width: self.width,
            height: self.height,
            pixels: self
                .linear
                .iter()
                .map(|&[r, g, b]| [r, g, b, 1.0])
                .collect(),
        }
    }

    /// The last frame as the PNG stores it: linear, 8 bits.
    pub fn rgb8(&self) -> Vec<u8> {
        self.linear
            .iter()
            .flat_map(|p| p.map(dvr::output::encode_unorm8))
            .collect()
    }
}

/// The engine's memory after a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemorySample {
    pub frame: usize,
    pub resident_kib: u64,
    /// Bytes and blocks of the host's allocator, which dvr allocates from.
    pub allocated_bytes: u64,
    pub blocks: usize,
}

/// How to run.
#[derive(Clone, Copy, Debug)]
pub struct RunOptions {
    pub frames: usize,
    /// Change the transfer function every this many frames (alternating, the scene's last);
    /// `None`: once, half-way.
    pub tf_every: Option<usize>,
    pub format: HostFormat,
    pub frames_in_flight: usize,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            frames: 30,
            tf_every: Some(10),
            format: HostFormat::Bgra8,
            frames_in_flight: 2,
        }
    }
}

static VALIDATION_ERRORS: AtomicU64 = AtomicU64::new(0);

unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    _user: *mut c_void,
) -> vk::Bool32 {
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        VALIDATION_ERRORS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: the loader passes valid callback data.
        let message = unsafe { CStr::from_ptr((*data).p_message) };
        eprintln!("host: validation error: {}", message.to_string_lossy());
    }
    vk::FALSE
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: host OUT.png [--frames N] [--tf-every K] [--format bgra8|rgba16f|srgb8] [--frames-in-flight F] [--scene S]";
    let Some(out) = args.first().filter(|a| !a.starts_with("--")) else {
        eprintln!("{usage}");
        return ExitCode::from(2);
    };
    let mut options = RunOptions::default();
    let mut scene = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/embed.toml");
    let mut rest = args[1..].iter();
    while let Some(flag) = rest.next() {
        let Some(value) = rest.next() else {
            eprintln!("{usage}");
            return ExitCode::from(2);
        };
        let count = value.parse::<usize>().ok();
        match (flag.as_str(), count) {
            ("--frames", Some(n)) if n >= 2 => options.frames = n,
            ("--tf-every", Some(k)) if k >= 1 => options.tf_every = Some(k),
            ("--frames-in-flight", Some(f)) if (1..=16).contains(&f) => {
                options.frames_in_flight = f
            }
            ("--format", _) if value == "bgra8" => options.format = HostFormat::Bgra8,
            ("--format", _) if value == "rgba16f" => options.format = HostFormat::Rgba16f,
            ("--format", _) if value == "srgb8" => options.format = HostFormat::Srgb8,
            ("--scene", _) => scene = value.into(),
            _ => {
                eprintln!("{usage}");
                return ExitCode::from(2);
            }
        }
    }
    match run(&scene, &options) {
        Ok(output) => {
            for line in &output.report {
                println!("{line}");
            }
            let image = image::RgbImage::from_raw(output.width, output.height, output.rgb8());
            let written = image
                .ok_or_else(|| "the frame has the wrong size".to_owned())
                .and_then(|i| i.save(out).map_err(|e| e.to_string()));
            match written {
                Ok(()) if output.validation_errors == 0 => {
                    println!("host: wrote {out}");
                    ExitCode::SUCCESS
                }
                Ok(()) => {
                    eprintln!("host: {} validation errors", output.validation_errors);
                    ExitCode::FAILURE
                }
                Err(e) => {
                    eprintln!("host: {out}: {e}");
                    ExitCode::from(2)
                }
            }
        }
        Err(e) => {
            eprintln!("host: {e}");
            ExitCode::from(2)
        }
    }
}

/// An image of the engine's, with its memory and view.
struct HostImage {
    image: vk::Image,
    view: vk::ImageView,
    allocation: Option<Allocation>,
}

/// The engine's per-frame resources.
struct FrameSlot {
    color: HostImage,
    depth: HostImage,
    cmd: vk::CommandBuffer,
    fence: vk::Fence,
}

type Fallible<T> = std::result::Result<T, String>;

fn vk_err(what: &'static str) -> impl Fn(vk::Result) -> String {
    move |e| format!("{what}: {e}")
}

/// Renders `options.frames` frames of the scene at `scene_path` as a host engine would.
pub fn run(scene_path: &Path, options: &RunOptions) -> Fallible<Output> {
    let scene = Scene::load(scene_path).map_err(|e| e.to_string())?;
    let volume = scene.load_volume().map_err(|e| e.to_string())?;
    let (width, height) = (scene.camera.width, scene.camera.height);
    // SAFETY: the Vulkan calls below follow the specification's rules; every handle is
    // destroyed once, after the device is idle, in reverse order of creation.
    unsafe {
        let entry = dvr::ash::Entry::load().map_err(|e| e.to_string())?;
        let layer = c"VK_LAYER_KHRONOS_validation";
        let has_layer = entry
            .enumerate_instance_layer_properties()
            .map_err(vk_err("layers"))?
            .iter()
            .any(|l| CStr::from_ptr(l.layer_name.as_ptr()) == layer);
        let layers: Vec<*const i8> = if has_layer {
            vec![layer.as_ptr()]
        } else {
            Vec::new()
        };
        let extensions = [dvr::ash::ext::debug_utils::NAME.as_ptr()];
        let app = vk::ApplicationInfo::default()
            .application_name(c"dvr example host")
            .api_version(vk::API_VERSION_1_3);
        let instance = entry
            .create_instance(
                &vk::InstanceCreateInfo::default()
                    .application_info(&app)
                    .enabled_layer_names(&layers)
                    .enabled_extension_names(&extensions),
                None,
            )
            .map_err(vk_err("vkCreateInstance"))?;
        let debug = dvr::ash::ext::debug_utils::Instance::new(&entry, &instance);
        let messenger = debug
            .create_debug_utils_messenger(
                &vk::DebugUtilsMessengerCreateInfoEXT::default()
                    .message_severity(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR)
                    .message_type(vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION)
                    .pfn_user_callback(Some(on_message)),
                None,
            )
            .map_err(vk_err("vkCreateDebugUtilsMessengerEXT"))?;

        // A Vulkan 1.3 device with a graphics queue, and the features dvr says it needs.
        let (physical, family) = instance
            .enumerate_physical_devices()
            .map_err(vk_err("devices"))?
            .into_iter()
            .filter(|&p| {
                instance.get_physical_device_properties(p).api_version >= vk::API_VERSION_1_3
            })
            .find_map(|p| {
                instance
                    .get_physical_device_queue_family_properties(p)
                    .iter()
                    .position(|f| {
                        f.queue_flags
                            .contains(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
                    })
                    .map(|f| (p, f as u32))
            })
            .ok_or("no Vulkan 1.3 device with a graphics queue")?;
        let needed = required_device_features();
        let mut features13 = needed.vulkan13();
        let device_extensions: Vec<*const i8> =
            needed.extensions().iter().map(|n| n.as_ptr()).collect();
        let priorities = [1.0];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(family)
            .queue_priorities(&priorities)];
        let device = instance
            .create_device(
                physical,
                &vk::DeviceCreateInfo::default()
                    .queue_create_infos(&queues)
                    .enabled_extension_names(&device_extensions)
                    .push_next(&mut features13),
                None,
            )
            .map_err(vk_err("vkCreateDevice"))?;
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
            .map_err(|e| e.to_string())?,
        ));
        let pool = device
            .create_command_pool(
                &vk::CommandPoolCreateInfo::default()
                    .queue_family_index(family)
                    .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                None,
            )
            .map_err(vk_err("vkCreateCommandPool"))?;

        let result = (|| -> Fallible<Output> {
            let ctx = Context::from_host(HostHandles {
                entry: entry.clone(),
                instance: instance.clone(),
                physical_device: physical,
                device: device.clone(),
                queue_family_index: family,
                queue,
                allocator: Some(allocator.clone()),
                debug_utils_enabled: true,
                enabled_features: needed,
                pipeline_cache: vk::PipelineCache::null(),
            })
            .map_err(|e| e.to_string())?;
            let engine = Engine {
                device: &device,
                allocator: &allocator,
                extent: vk::Extent2D { width, height },
                format: options.format,
            };
            let output = engine.render(&ctx, pool, queue, (&scene, &volume), options);
            device
                .device_wait_idle()
                .map_err(vk_err("vkDeviceWaitIdle"))?;
            output
        })();
        device.destroy_command_pool(pool, None);
        if Arc::strong_count(&allocator) != 1 {
            eprintln!("host: the library kept a reference to the host's allocator");
        }
        drop(allocator);
        device.destroy_device(None);
        debug.destroy_debug_utils_messenger(messenger, None);
        instance.destroy_instance(None);
        let mut output = result?;
        output.validation_errors = VALIDATION_ERRORS.load(Ordering::Relaxed);
        Ok(output)
    }
}

/// The engine's device-level state a frame needs.
struct Engine<'a> {
    device: &'a dvr::ash::Device,
    allocator: &'a Arc<Mutex<Allocator>>,
    extent: vk::Extent2D,
    format: HostFormat,
}

impl Engine<'_> {
    /// # Safety
    /// `ctx` wraps this engine's device and queue; `pool` is the engine's command pool.
    unsafe fn render(
        &self,
        ctx: &Context,
        pool: vk::CommandPool,
        queue: vk::Queue,
        (scene, volume): (&Scene, &dvr::volume::Volume),
        options: &RunOptions,
    ) -> Fallible<Output> {
        let device = self.device;
        let err = |e: dvr::Error| e.to_string();
        // The volume, its transfer function (a first one, then the scene's), and a renderer
        // built for the engine's target: its colour format, its depth, its frames in flight.
        let frames_in_flight = options.frames_in_flight;
        let color_format = self.format.vk();
        let texture = VolumeTexture::upload(ctx, volume, UploadOptions::default()).map_err(err)?;
        let first_tf = recoloured(&scene.transfer).map_err(err)?;
        let mut table = TransferTexture::new(ctx, &first_tf, table_size_for(ctx)).map_err(err)?;
        let mut staging = table
            .staging_ring(ctx, frames_in_flight as u32)
            .map_err(err)?;
        let desc = TargetDesc {
            color_format,
            depth_format: Some(DEPTH_FORMAT),
            samples: vk::SampleCountFlags::TYPE_1,
            extent: self.extent,
            frames_in_flight: frames_in_flight as u32,
            host_scope: None,
        };
        let (mut renderer, _) =
            dvr::headless::scene_renderer::build_renderer(ctx, scene, (&texture, &table), &desc)
                .map_err(err)?;
        let view = View::of_camera(
            &scene.camera,
            dvr::render::camera_reach(&scene.camera) + 4.0,
        );
        let settings = FrameSettings {
            view,
            sampling: scene.render.sampling,
            early_termination: scene.render.early_termination,
            jitter_seed: scene.render.jitter.then_some(scene.render.jitter_seed),
        };
        let meshes = MeshPipeline::new(self, &scene.opaque)?;
        let readback = self.buffer(
            u64::from(self.extent.width)
                * u64::from(self.extent.height)
                * self.format.texel_bytes() as u64,
            vk::BufferUsageFlags::TRANSFER_DST,
            MemoryLocation::GpuToCpu,
        )?;
        let mut slots = Vec::new();
        for _ in 0..frames_in_flight {
            let cmd = device
                .allocate_command_buffers(
                    &vk::CommandBufferAllocateInfo::default()
                        .command_pool(pool)
                        .command_buffer_count(1),
                )
                .map_err(vk_err("vkAllocateCommandBuffers"))?[0];
            slots.push(FrameSlot {
                color: self.image(
                    color_format,
                    vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::TRANSFER_SRC,
                    vk::ImageAspectFlags::COLOR,
                )?,
                depth: self.image(DEPTH_FORMAT, DEPTH_USAGE, vk::ImageAspectFlags::DEPTH)?,
                cmd,
                fence: device
                    .create_fence(
                        &vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED),
                        None,
                    )
                    .map_err(vk_err("vkCreateFence"))?,
            });
        }
        let mut report = Vec::new();
        let mut memory = Vec::new();
        let mut record_us = Vec::new();
        let mut update_us = Vec::new();
        let outcome = (|| -> Fallible<()> {
            for frame in 0..options.frames {
                let index = frame % frames_in_flight;
                let slot = &slots[index];
                device
                    .wait_for_fences(&[slot.fence], true, u64::MAX)
                    .map_err(vk_err("vkWaitForFences"))?;
                device
                    .reset_fences(&[slot.fence])
                    .map_err(vk_err("vkResetFences"))?;
                device
                    .begin_command_buffer(
                        slot.cmd,
                        &vk::CommandBufferBeginInfo::default()
                            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                    )
                    .map_err(vk_err("vkBeginCommandBuffer"))?;
                let cmd = slot.cmd;
                meshes.cmd_draw(self, cmd, slot, scene.render.background, &view);
                // The transfer function changes: once half-way, or every `tf_every` frames.
                let change = match options.tf_every {
                    Some(k) => frame % k == 0,
                    None => frame == options.frames / 2 || frame == 0,
                };
                let recording = Instant::now();
                if change {
                    // Alternating so that the last update is the scene's function.
                    let later = match options.tf_every {
                        Some(k) => ((options.frames - 1) / k - frame / k) % 2 == 0,
                        None => frame > 0,
                    };
                    let tf = if later { &scene.transfer } else { &first_tf };
                    let updating = Instant::now();
                    table
                        .cmd_update(cmd, &mut staging, index, tf)
                        .map_err(err)?;
                    update_us.push(updating.elapsed().as_secs_f64() * 1e6);
                }
                renderer.prepare(index, &settings).map_err(err)?;
                let target = TargetView {
                    image: slot.color.image,
                    view: slot.color.view,
                    format: color_format,
                    extent: self.extent,
                    region: None,
                    depth: Some(dvr::render::DepthView::read_only(
                        slot.depth.view,
                        DEPTH_FORMAT,
                        DEPTH_USAGE,
                    )),
                };
                renderer.cmd_draw(cmd, index, &target, None).map_err(err)?;
                record_us.push(recording.elapsed().as_secs_f64() * 1e6);
                if frame + 1 == options.frames {
                    self.cmd_read_back(cmd, slot.color.image, readback.0);
                }
                device
                    .end_command_buffer(cmd)
                    .map_err(vk_err("vkEndCommandBuffer"))?;
                let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
                let submit = vk::SubmitInfo2::default().command_buffer_infos(&cmds);
                device
                    .queue_submit2(queue, &[submit], slot.fence)
                    .map_err(vk_err("vkQueueSubmit2"))?;
                if options.tf_every.is_some() && (frame + 1) % 100 == 0 {
                    let allocator = self.allocator.lock().map(|a| a.generate_report());
                    let sample = MemorySample {
                        frame: frame + 1,
                        resident_kib: resident_kib(),
                        allocated_bytes: allocator.as_ref().map_or(0, |r| r.total_allocated_bytes),
                        blocks: allocator.as_ref().map_or(0, |r| r.blocks.len()),
                    };
                    report.push(format!(
                        "frame {}: rss {} KiB, host allocator {} KiB in {} blocks, record {:.1} us median, table update {:.1} us median ({:.1} mean)",
                        sample.frame,
                        sample.resident_kib,
                        sample.allocated_bytes / 1024,
                        sample.blocks,
                        median(&mut record_us),
                        median(&mut update_us),
                        update_us.iter().sum::<f64>() / update_us.len().max(1) as f64,
                    ));
                    memory.push(sample);
                }
            }
            Ok(())
        })();
        device
            .device_wait_idle()
            .map_err(vk_err("vkDeviceWaitIdle"))?;
        outcome?;
        let texels = readback
            .1
            .as_ref()
            .and_then(|a| a.mapped_slice())
            .ok_or("the readback buffer is not mapped")?;
        let linear = texels
            .chunks_exact(self.format.texel_bytes())
            .map(|texel| self.format.decode(texel))
            .collect();
        drop(renderer);
        for slot in slots {
            device.destroy_fence(slot.fence, None);
            self.destroy_image(slot.color);
            self.destroy_image(slot.depth);
        }
        meshes.destroy(self);
        self.destroy_buffer(readback);
        Ok(Output {
            width: self.extent.width,
            height: self.extent.height,
            linear,
            validation_errors: 0,
            report,
            memory,
        })
    }

    /// An image of the engine's size, in device memory, with a view of `aspect`.
    unsafe fn image(
        &self,
        format: vk::Format,
        usage: vk::ImageUsageFlags,
        aspect: vk::ImageAspectFlags,
    ) -> Fallible<HostImage> {
        let device = self.device;
        let image = device
            .create_image(
                &vk::ImageCreateInfo::default()
                    .image_type(vk::ImageType::TYPE_2D)
                    .format(format)
                    .extent(vk::Extent3D {
                        width: self.extent.width,
                        height: self.extent.height,
                        depth: 1,
                    })
                    .mip_levels(1)
                    .array_layers(1)
                    .samples(vk::SampleCountFlags::TYPE_1)
                    .usage(usage),
                None,
            )
            .map_err(vk_err("vkCreateImage"))?;
        let allocation = self
            .allocator
            .lock()
            .map_err(|_| "allocator lock")?
            .allocate(&AllocationCreateDesc {
                name: "engine image",
                requirements: device.get_image_memory_requirements(image),
                location: MemoryLocation::GpuOnly,
                linear: false,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|e| e.to_string())?;
        device
            .bind_image_memory(image, allocation.memory(), allocation.offset())
            .map_err(vk_err("vkBindImageMemory"))?;
        let view = device
            .create_image_view(
                &vk::ImageViewCreateInfo::default()
                    .image(image)
                    .view_type(vk::ImageViewType::TYPE_2D)
                    .format(format)
                    .subresource_range(range(aspect)),
                None,
            )
            .map_err(vk_err("vkCreateImageView"))?;
        Ok(HostImage {
            image,
            view,
            allocation: Some(allocation),
        })
    }

    unsafe fn destroy_image(&self, mut image: HostImage) {
        self.device.destroy_image_view(image.view, None);
        self.device.destroy_image(image.image, None);
        if let (Some(allocation), Ok(mut allocator)) =
            (image.allocation.take(), self.allocator.lock())
        {
            let _ = allocator.free(allocation);
        }
    }

    unsafe fn buffer(
        &self,
        size: u64,
        usage: vk::BufferUsageFlags,
        location: MemoryLocation,
    ) -> Fallible<(vk::Buffer, Option<Allocation>)> {
        let device = self.device;
        let buffer = device
            .create_buffer(
                &vk::BufferCreateInfo::default().size(size).usage(usage),
                None,
            )
            .map_err(vk_err("vkCreateBuffer"))?;
        let allocation = self
            .allocator
            .lock()
            .map_err(|_| "allocator lock")?
            .allocate(&AllocationCreateDesc {
                name: "engine buffer",
                requirements: device.get_buffer_memory_requirements(buffer),
                location,
                linear: true,
                allocation_scheme: AllocationScheme::GpuAllocatorManaged,
            })
            .map_err(|e| e.to_string())?;
        device
            .bind_buffer_memory(buffer, allocation.memory(), allocation.offset())
            .map_err(vk_err("vkBindBufferMemory"))?;
        Ok((buffer, Some(allocation)))
    }

    unsafe fn destroy_buffer(&self, (buffer, allocation): (vk::Buffer, Option<Allocation>)) {
        self.device.destroy_buffer(buffer, None);
        if let (Some(allocation), Ok(mut allocator)) = (allocation, self.allocator.lock()) {
            let _ = allocator.free(allocation);
        }
    }

    /// Copies the colour image (left in `COLOR_ATTACHMENT_OPTIMAL` by dvr) into `buffer`.
    unsafe fn cmd_read_back(&self, cmd: vk::CommandBuffer, image: vk::Image, buffer: vk::Buffer) {
        let device = self.device;
        barrier(
            device,
            cmd,
            image,
            range(vk::ImageAspectFlags::COLOR),
            (
                vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
                vk::AccessFlags2::COLOR_ATTACHMENT_WRITE,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            ),
            (
                vk::PipelineStageFlags2::COPY,
                vk::AccessFlags2::TRANSFER_READ,
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            ),
        );
        let region = vk::BufferImageCopy::default()
            .image_subresource(
                vk::ImageSubresourceLayers::default()
                    .aspect_mask(vk::ImageAspectFlags::COLOR)
                    .layer_count(1),
            )
            .image_extent(vk::Extent3D {
                width: self.extent.width,
                height: self.extent.height,
                depth: 1,
            });
        device.cmd_copy_image_to_buffer(
            cmd,
            image,
            vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
            buffer,
            &[region],
        );
        let to_host = vk::MemoryBarrier2::default()
            .src_stage_mask(vk::PipelineStageFlags2::COPY)
            .src_access_mask(vk::AccessFlags2::TRANSFER_WRITE)
            .dst_stage_mask(vk::PipelineStageFlags2::HOST)
            .dst_access_mask(vk::AccessFlags2::HOST_READ);
        device.cmd_pipeline_barrier2(
            cmd,
            &vk::DependencyInfo::default().memory_barriers(&[to_host]),
        );
    }
}

/// The engine's mesh pipeline and the vertex buffer of the scene's quads.
struct MeshPipeline {
    layout: vk::PipelineLayout,
    pipeline: vk::Pipeline,
    vertices: (vk::Buffer, Option<Allocation>),
    vertex_count: u32,
}

impl MeshPipeline {
    /// Compiles the mesh shaders and uploads two triangles per quad (position, colour).
    unsafe fn new(engine: &Engine<'_>, quads: &[dvr::opaque::OpaqueQuad]) -> Fallible<Self> {
        let device = engine.device;
        let floats: Vec<f32> = quads
            .iter()
            .flat_map(|q| {
                [0, 1, 2, 0, 2, 3].map(|i| {
                    let (p, c) = (q.corners[i], q.color);
                    [p.x, p.y, p.z, c[0], c[1], c[2]].map(|v| v as f32)
                })
            })
            .flatten()
            .collect();
        let bytes: Vec<u8> = floats.iter().flat_map(|v| v.to_le_bytes()).collect();
        let mut vertices = engine.buffer(
            bytes.len().max(4) as u64,
            vk::BufferUsageFlags::VERTEX_BUFFER,
            MemoryLocation::CpuToGpu,
        )?;
        vertices
            .1
            .as_mut()
            .and_then(|a| a.mapped_slice_mut())
            .ok_or("the vertex buffer is not mapped")?[..bytes.len()]
            .copy_from_slice(&bytes);
        let compiler = shaderc::Compiler::new().map_err(|e| e.to_string())?;
        let module = |source: &str, kind, name: &str| -> Fallible<vk::ShaderModule> {
            let words = compiler
                .compile_into_spirv(source, kind, name, "main", None)
                .map_err(|e| e.to_string())?;
            device
                .create_shader_module(
                    &vk::ShaderModuleCreateInfo::default().code(words.as_binary()),
                    None,
                )
                .map_err(vk_err("vkCreateShaderModule"))
        };
        let vertex = module(MESH_VERTEX, shaderc::ShaderKind::Vertex, "mesh.vert")?;
        let fragment = module(MESH_FRAGMENT, shaderc::ShaderKind::Fragment, "mesh.frag")?;
        let push = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::VERTEX)
            .size(64)];
        let layout = device
            .create_pipeline_layout(
                &vk::PipelineLayoutCreateInfo::default().push_constant_ranges(&push),
                None,
            )
            .map_err(vk_err("vkCreatePipelineLayout"))?;
        let stages = [
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::VERTEX)
                .module(vertex)
                .name(c"main"),
            vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::FRAGMENT)
                .module(fragment)
                .name(c"main"),
        ];
        let bindings = [vk::VertexInputBindingDescription::default()
            .stride(24)
            .input_rate(vk::VertexInputRate::VERTEX)];
        let attributes = [
            vk::VertexInputAttributeDescription::default()
                .location(0)
                .format(vk::Format::R32G32B32_SFLOAT),
            vk::VertexInputAttributeDescription::default()
                .location(1)
                .format(vk::Format::R32G32B32_SFLOAT)
                .offset(12),
        ];
        let vertex_input = vk::PipelineVertexInputStateCreateInfo::default()
            .vertex_binding_descriptions(&bindings)
            .vertex_attribute_descriptions(&attributes);
        let assembly = vk::PipelineInputAssemblyStateCreateInfo::default()
            .topology(vk::PrimitiveTopology::TRIANGLE_LIST);
        let viewport = vk::PipelineViewportStateCreateInfo::default()
            .viewport_count(1)
            .scissor_count(1);
        let raster = vk::PipelineRasterizationStateCreateInfo::default()
            .polygon_mode(vk::PolygonMode::FILL)
            .cull_mode(vk::CullModeFlags::NONE)
            .line_width(1.0);
        let multisample = vk::PipelineMultisampleStateCreateInfo::default()
            .rasterization_samples(vk::SampleCountFlags::TYPE_1);
        // The engine's projection is reversed-Z: nearer is greater.
        let depth = vk::PipelineDepthStencilStateCreateInfo::default()
            .depth_test_enable(true)
            .depth_write_enable(true)
            .depth_compare_op(vk::CompareOp::GREATER);
        let blend_attachments = [vk::PipelineColorBlendAttachmentState::default()
            .color_write_mask(vk::ColorComponentFlags::RGBA)];
        let blend =
            vk::PipelineColorBlendStateCreateInfo::default().attachments(&blend_attachments);
        let dynamic_states = [vk::DynamicState::VIEWPORT, vk::DynamicState::SCISSOR];
        let dynamic = vk::PipelineDynamicStateCreateInfo::default().dynamic_states(&dynamic_states);
        let formats = [engine.format.vk()];
        let mut rendering = vk::PipelineRenderingCreateInfo::default()
            .color_attachment_formats(&formats)
            .depth_attachment_format(DEPTH_FORMAT);
        let info = vk::GraphicsPipelineCreateInfo::default()
            .stages(&stages)
            .vertex_input_state(&vertex_input)
            .input_assembly_state(&assembly)
            .viewport_state(&viewport)
            .rasterization_state(&raster)
            .multisample_state(&multisample)
            .depth_stencil_state(&depth)
            .color_blend_state(&blend)
            .dynamic_state(&dynamic)
            .layout(layout)
            .push_next(&mut rendering);
        let pipeline = device
            .create_graphics_pipelines(vk::PipelineCache::null(), &[info], None)
            .map_err(|(_, e)| format!("vkCreateGraphicsPipelines: {e}"))?[0];
        device.destroy_shader_module(vertex, None);
        device.destroy_shader_module(fragment, None);
        Ok(Self {
            layout,
            pipeline,
            vertices,
            vertex_count: (floats.len() / 6) as u32,
        })
    }

    /// Clears the frame's colour to `background` (alpha 0) and depth to far, draws the meshes,
    /// and hands the depth to dvr in `DEPTH_STENCIL_READ_ONLY_OPTIMAL`.
    unsafe fn cmd_draw(
        &self,
        engine: &Engine<'_>,
        cmd: vk::CommandBuffer,
        slot: &FrameSlot,
        background: [f64; 3],
        view: &View,
    ) {
        let device = engine.device;
        let extent = engine.extent;
        // The previous use of these images (two frames ago) has completed: discard them.
        barrier(
            device,
            cmd,
            slot.color.image,
            range(vk::ImageAspectFlags::COLOR),
            (
                vk::PipelineStageFlags2::ALL_COMMANDS,
                vk::AccessFlags2::NONE,
                vk::ImageLayout::UNDEFINED,
            ),
            (
                vk::PipelineStageFlags2::COLOR_ATTACHMENT_OUTPUT,
                vk::AccessFlags2::COLOR_ATTACHMENT_WRITE,
                vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
            ),
        );
        let fragment_tests = vk::PipelineStageFlags2::EARLY_FRAGMENT_TESTS
            | vk::PipelineStageFlags2::LATE_FRAGMENT_TESTS;
        barrier(
            device,
            cmd,
            slot.depth.image,
            range(vk::ImageAspectFlags::DEPTH),
            (
                vk::PipelineStageFlags2::ALL_COMMANDS,
                vk::AccessFlags2::NONE,
                vk::ImageLayout::UNDEFINED,
            ),
            (
                fragment_tests,
                vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE
                    | vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_READ,
                vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
            ),
        );
        let [r, g, b] = background.map(|c| c as f32);
        let color = [vk::RenderingAttachmentInfo::default()
            .image_view(slot.color.view)
            .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                color: vk::ClearColorValue {
                    float32: [r, g, b, 0.0],
                },
            })];
        let depth = vk::RenderingAttachmentInfo::default()
            .image_view(slot.depth.view)
            .image_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: 0,
                },
            });
        let area = vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent,
        };
        device.cmd_begin_rendering(
            cmd,
            &vk::RenderingInfo::default()
                .render_area(area)
                .layer_count(1)
                .color_attachments(&color)
                .depth_attachment(&depth),
        );
        device.cmd_set_viewport(
            cmd,
            0,
            &[vk::Viewport {
                x: 0.0,
                y: 0.0,
                width: extent.width as f32,
                height: extent.height as f32,
                min_depth: 0.0,
                max_depth: 1.0,
            }],
        );
        device.cmd_set_scissor(cmd, 0, &[area]);
        device.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::GRAPHICS, self.pipeline);
        device.cmd_bind_vertex_buffers(cmd, 0, &[self.vertices.0], &[0]);
        let matrix: Vec<u8> = view
            .clip_from_box()
            .as_mat4()
            .to_cols_array()
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        device.cmd_push_constants(cmd, self.layout, vk::ShaderStageFlags::VERTEX, 0, &matrix);
        device.cmd_draw(cmd, self.vertex_count, 1, 0, 0);
        device.cmd_end_rendering(cmd);
        barrier(
            device,
            cmd,
            slot.depth.image,
            range(vk::ImageAspectFlags::DEPTH),
            (
                fragment_tests,
                vk::AccessFlags2::DEPTH_STENCIL_ATTACHMENT_WRITE,
                vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL,
            ),
            (
                vk::PipelineStageFlags2::FRAGMENT_SHADER,
                vk::AccessFlags2::SHADER_SAMPLED_READ,
                vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL,
            ),
        );
    }

    unsafe fn destroy(self, engine: &Engine<'_>) {
        engine.device.destroy_pipeline(self.pipeline, None);
        engine.device.destroy_pipeline_layout(self.layout, None);
        engine.destroy_buffer(self.vertices);
    }
}

fn range(aspect: vk::ImageAspectFlags) -> vk::ImageSubresourceRange {
    vk::ImageSubresourceRange::default()
        .aspect_mask(aspect)
        .level_count(1)
        .layer_count(1)
}

type State = (vk::PipelineStageFlags2, vk::AccessFlags2, vk::ImageLayout);

/// One synchronization2 image barrier from `from` to `to`.
unsafe fn barrier(
    device: &dvr::ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    range: vk::ImageSubresourceRange,
    from: State,
    to: State,
) {
    let barrier = vk::ImageMemoryBarrier2::default()
        .image(image)
        .subresource_range(range)
        .src_stage_mask(from.0)
        .src_access_mask(from.1)
        .old_layout(from.2)
        .dst_stage_mask(to.0)
        .dst_access_mask(to.1)
        .new_layout(to.2);
    device.cmd_pipeline_barrier2(
        cmd,
        &vk::DependencyInfo::default().image_memory_barriers(&[barrier]),
    );
}

/// The scene's transfer function with its colours rotated (r, g, b -> b, r, g): the function
/// the engine starts with before switching to the scene's.
fn recoloured(tf: &TransferFunction) -> dvr::Result<TransferFunction> {
    let rows: Vec<[f64; 5]> = tf
        .points()
        .iter()
        .map(|p| {
            let [r, g, b, a] = p.rgba;
            [p.x, b, r, g, a]
        })
        .collect();
    TransferFunction::from_rows(&rows, tf.opacity_unit())
}

/// This process's resident memory in KiB (Linux; 0 elsewhere).
fn resident_kib() -> u64 {
    std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<u64>().ok())
        .map_or(0, |pages| pages * 4)
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(0.0)
}

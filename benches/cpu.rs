//! Criterion benchmarks of the CPU side: uploading a 256³ volume (u8 and u16), building the
//! transfer-function table, and recording one frame's command buffer (slicing and ray
//! casting). They need a Vulkan device (lavapipe will do): `cargo bench --bench cpu`.
//! No timing is asserted anywhere; see docs/PERFORMANCE.md for what was measured.

use ash::vk;
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use dvr::camera::{Camera, Projection};
use dvr::model::Compositing;
use dvr::model::Sampling;
use dvr::render::raycast::{CastOptions, Raycaster};
use dvr::render::slicing::{Slice3d, SliceOptions};
use dvr::render::{FrameSettings, Renderer};
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::texture::{table_entries, table_size_for, TransferTexture, DEFAULT_TABLE_SIZE};
use dvr::transfer::TransferFunction;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::{Volume, VoxelData};
use dvr::vulkan::{Context, ContextDesc, Validation};
use glam::DVec3;

const SIDE: u32 = 256;

fn context() -> Context {
    let desc = ContextDesc {
        validation: Validation::Off,
        ..ContextDesc::default()
    };
    Context::new(&desc).expect("a Vulkan device (lavapipe will do)")
}

fn transfer() -> TransferFunction {
    TransferFunction::from_rows(
        &[
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.3, 0.9, 0.5, 0.3, 0.02],
            [0.6, 1.0, 0.9, 0.7, 0.1],
            [1.0, 1.0, 1.0, 1.0, 0.5],
        ],
        1.0 / 256.0,
    )
    .expect("transfer function")
}

/// A deterministic 256³ volume of the given type (a ramp with some texture).
fn volume(u16: bool) -> Volume {
    let n = (SIDE * SIDE * SIDE) as usize;
    let value = |i: usize| ((i * 2_654_435_761) >> 7) as u32;
    let data = if u16 {
        VoxelData::U16((0..n).map(|i| value(i) as u16).collect())
    } else {
        VoxelData::U8((0..n).map(|i| value(i) as u8).collect())
    };
    Volume::new([SIDE; 3], [1.0; 3], data).expect("volume")
}

fn upload(c: &mut Criterion) {
    let ctx = context();
    let mut group = c.benchmark_group("upload 256^3");
    group.sample_size(10);
    for (name, is_u16) in [("u8", false), ("u16", true)] {
        let volume = volume(is_u16);
        group.throughput(Throughput::Bytes(volume.data().as_bytes().len() as u64));
        group.bench_function(name, |b| {
            b.iter(|| {
                VolumeTexture::upload(&ctx, &volume, UploadOptions::default()).expect("upload")
            })
        });
    }
    group.finish();
}

fn table(c: &mut Criterion) {
    let tf = transfer();
    c.bench_function("transfer table 16384 entries", |b| {
        b.iter(|| table_entries(&tf, DEFAULT_TABLE_SIZE, vk::Format::R32G32B32A32_SFLOAT))
    });
}

/// Records into a command buffer of its own pool, never submitted.
struct Recorder {
    ctx: Context,
    pool: vk::CommandPool,
    cmd: vk::CommandBuffer,
}

impl Recorder {
    fn new(ctx: &Context) -> Self {
        let device = ctx.device();
        let info =
            vk::CommandPoolCreateInfo::default().queue_family_index(ctx.queue_family_index());
        // SAFETY: valid device and create info.
        let pool = unsafe { device.create_command_pool(&info, None) }.expect("pool");
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool was just created on this device.
        let cmd = unsafe { device.allocate_command_buffers(&alloc) }.expect("command buffer")[0];
        Self {
            ctx: ctx.clone(),
            pool,
            cmd,
        }
    }

    /// Resets the pool, then begins, records and ends the buffer.
    fn record(&self, body: impl FnOnce(vk::CommandBuffer)) {
        let device = self.ctx.device();
        // SAFETY: the buffer is never submitted, so it is never pending.
        unsafe {
            device
                .reset_command_pool(self.pool, vk::CommandPoolResetFlags::empty())
                .expect("reset");
            device
                .begin_command_buffer(self.cmd, &vk::CommandBufferBeginInfo::default())
                .expect("begin");
        }
        body(self.cmd);
        // SAFETY: recording.
        unsafe { device.end_command_buffer(self.cmd) }.expect("end");
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        // SAFETY: nothing recorded here was submitted.
        unsafe { self.ctx.device().destroy_command_pool(self.pool, None) };
    }
}

fn recording(c: &mut Criterion) {
    let ctx = context();
    let volume =
        dvr::volume::synthetic::generate(dvr::volume::synthetic::Synthetic::Sphere, [64; 3])
            .expect("volume");
    let texture = VolumeTexture::upload(&ctx, &volume, UploadOptions::default()).expect("upload");
    let table = TransferTexture::new(&ctx, &transfer(), table_size_for(&ctx)).expect("table");
    let format = TargetFormat::Rgba16F;
    let target = RenderTarget::new(&ctx, 512, 512, format).expect("target");
    let camera = Camera {
        eye: DVec3::new(1.4, 0.9, 1.8),
        target: DVec3::ZERO,
        up: DVec3::Y,
        projection: Projection::Perspective { fov_y: 30.0 },
        width: 512,
        height: 512,
    };
    let recorder = Recorder::new(&ctx);
    let mut group = c.benchmark_group("record one frame");

    let mut slicer = Slice3d::new(
        &ctx,
        (&texture, &table),
        SliceOptions {
            compositing: Compositing::Under,
            framebuffer: format,
            shading: None,
            classify: dvr::render::Classify::Post,
        },
        &target.desc(),
    )
    .expect("slicer");
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        slicer
            .prepare(0, &FrameSettings::new(&camera, Sampling::Step(1.0 / 256.0)))
            .expect("prepare")
    };
    group.bench_function("slice3d", |b| {
        b.iter(|| {
            recorder.record(|cmd| {
                // SAFETY: recording outside a rendering scope; never submitted.
                unsafe { slicer.cmd_draw(cmd, 0, &target.view(), None) }.expect("record")
            })
        })
    });

    let options = CastOptions {
        compositing: Compositing::Under,
        framebuffer: format,
        shading: None,
        empty_space_skipping: true,
        classify: dvr::render::Classify::Post,
    };
    let mut caster =
        Raycaster::new(&ctx, (&texture, &table), options, &target.desc()).expect("ray caster");
    // SAFETY: every earlier frame of this renderer was submitted and waited for.
    unsafe {
        caster
            .prepare(
                0,
                &FrameSettings {
                    early_termination: 0.99,
                    ..FrameSettings::new(&camera, Sampling::Step(1.0 / 256.0))
                },
            )
            .expect("prepare")
    };
    group.bench_function("raycast", |b| {
        b.iter(|| {
            recorder.record(|cmd| {
                // SAFETY: as above.
                unsafe { caster.cmd_draw(cmd, 0, &target.view(), None) }.expect("record")
            })
        })
    });
    group.finish();
    ctx.wait_idle().expect("idle");
}

criterion_group!(benches, upload, table, recording);
criterion_main!(benches);

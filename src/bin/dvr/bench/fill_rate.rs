//! The fill-rate and blending roofline that slicing runs against: `layers` full-screen quads
//! (one instanced draw of a full-screen triangle, so each layer shades every pixel exactly
//! once) with a trivial fragment shader, and again with one 3D-texture fetch and one
//! transfer-function lookup per fragment (`shaders/bench/fill.frag`), for each blend state
//! and framebuffer format. The rate is fragments over GPU time (timestamp queries); fragments
//! are the pipeline-statistics count where the device has one, else `width * height * layers`.

use ash::vk;
use serde::Serialize;

use super::stats::{median_count, Summary};
use dvr::error::{Error, Result};
use dvr::headless::offscreen::time_frame;
use dvr::headless::roofline::{FillPush, FILL_BINDINGS as BINDINGS, FILL_STAGES as STAGES};
use dvr::model::Compositing;
use dvr::render::blend;
use dvr::render::renderer::TargetView;
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::transfer::TransferFunction;
use dvr::volume::synthetic::{generate, Synthetic};
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::volume::Volume;
use dvr::vulkan::descriptor::DescriptorSet;
use dvr::vulkan::interface::push_bytes;
use dvr::vulkan::pipeline::{GraphicsDesc, Pipeline};
use dvr::vulkan::rendering::{cmd_begin_rendering, Load};
use dvr::vulkan::Context;

/// The most layers one roofline draw takes.
pub const MAX_LAYERS: u32 = 1 << 16;

/// The blend state of a roofline draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum BlendMode {
    /// Blending off: every fragment replaces the pixel.
    None,
    /// Back to front, premultiplied ([`blend::over`]).
    Over,
    /// Front to back ([`blend::under`]).
    Under,
    /// `VK_BLEND_OP_MAX` ([`blend::extremum`]), as MIP uses.
    Max,
}

impl BlendMode {
    pub const ALL: [Self; 4] = [Self::None, Self::Over, Self::Under, Self::Max];

    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Over => "over",
            Self::Under => "under",
            Self::Max => "max",
        }
    }

    fn state(self) -> vk::PipelineColorBlendAttachmentState {
        match self {
            Self::None => blend::replace(),
            Self::Over => blend::over(),
            Self::Under => blend::under(),
            Self::Max => blend::extremum(vk::BlendOp::MAX),
        }
    }

    /// The blend state slicing uses for `compositing` (x-ray's attenuation costs what `over`
    /// costs; MinIP's `MIN` what `MAX` costs).
    pub fn of_compositing(compositing: Compositing) -> Self {
        match compositing {
            Compositing::Under => Self::Under,
            Compositing::Over | Compositing::XRay => Self::Over,
            Compositing::Mip | Compositing::MinIp => Self::Max,
        }
    }
}

/// What each roofline fragment does.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum FillShader {
    /// Writes a constant.
    Trivial,
    /// One 3D-texture fetch and one transfer-function lookup.
    Fetch,
    /// Two 3D-texture fetches and their maximum, as a MIP or MinIP slice fragment samples its
    /// plane and half-way to the next.
    Extremum,
}

impl FillShader {
    pub const ALL: [Self; 3] = [Self::Trivial, Self::Fetch, Self::Extremum];

    pub fn name(self) -> &'static str {
        match self {
            Self::Trivial => "trivial",
            Self::Fetch => "fetch",
            Self::Extremum => "extremum",
        }
    }

    /// The roofline of slicing with `compositing`: what each of its fragments cannot do
    /// without.
    pub fn of_compositing(compositing: Compositing) -> Self {
        if compositing.is_extremum() {
            Self::Extremum
        } else {
            Self::Fetch
        }
    }
}

/// One roofline measurement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FillRateResult {
    pub shader: FillShader,
    pub blend: BlendMode,
    pub framebuffer: &'static str,
    pub width: u32,
    pub height: u32,
    pub layers: u32,
    /// Fragments of one frame: `width * height * layers` (each layer covers every pixel once).
    pub fragments: u64,
    /// Fragment-shader invocations the device counted (median over the measured frames), where
    /// it counts them; lavapipe counts a few percent more than were shaded (whole blocks at
    /// the triangle's edges).
    pub fragments_counted: Option<u64>,
    /// GPU time per frame, in milliseconds.
    pub gpu_ms: Summary,
    /// Fragments per second at the median GPU time.
    pub fragments_per_s: f64,
    /// Counted fragments per second at the median GPU time: what a bench's rate, which only
    /// has the count, compares with.
    pub counted_fragments_per_s: Option<f64>,
}

/// What to measure.
#[derive(Clone, Debug, PartialEq)]
pub struct FillRateOptions {
    pub width: u32,
    pub height: u32,
    pub layers: u32,
    pub formats: Vec<TargetFormat>,
    pub blends: Vec<BlendMode>,
    pub shaders: Vec<FillShader>,
    /// Measured frames per configuration, after `warmup` unmeasured ones.
    pub frames: u32,
    pub warmup: u32,
}

impl Default for FillRateOptions {
    fn default() -> Self {
        Self {
            width: 512,
            height: 512,
            layers: 256,
            formats: TargetFormat::ALL.to_vec(),
            blends: BlendMode::ALL.to_vec(),
            shaders: FillShader::ALL.to_vec(),
            frames: 3,
            warmup: 1,
        }
    }
}

/// The roofline's inputs: a volume (a bench's own, or a small synthetic one) and a transfer
/// table, bound for the `fetch` and `extremum` shaders.
pub struct FillRate {
    ctx: Context,
    // Declared before the textures it points at, so it is dropped first.
    set: DescriptorSet,
    _table: TransferTexture,
    _volume: VolumeTexture,
}

/// The roofline's bindings (the fetching variants'): the volume and the transfer table.
/// One recorded roofline frame.
struct FillPass<'a> {
    ctx: &'a Context,
    pipeline: &'a Pipeline,
    set: Option<vk::DescriptorSet>,
    layers: u32,
    push: FillPush,
}

impl FillPass<'_> {
    /// Records the frame's quads into `target`.
    ///
    /// # Safety
    /// `cmd` must be recording outside a rendering scope, `target` in
    /// `COLOR_ATTACHMENT_OPTIMAL`; the set's textures must outlive the commands.
    unsafe fn record(&self, cmd: vk::CommandBuffer, target: &TargetView) -> Result<()> {
        let device = self.ctx.device();
        let sets: Vec<vk::DescriptorSet> = self.set.into_iter().collect();
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_begin_rendering(
                device,
                cmd,
                target.extent,
                &[(target.view, Load::Clear([0.0; 4]))],
                None,
            );
            self.pipeline.bind(cmd, &sets);
            self.pipeline.push_constants(cmd, &self.push);
            device.cmd_draw(cmd, 3, self.layers, 0, 0);
            device.cmd_end_rendering(cmd);
        }
        Ok(())
    }
}

impl FillRate {
    /// A roofline that samples `volume`, so that its fetches meet the caches as a scene's do;
    /// `None`: a 64³ Marschner-Lobb volume.
    pub fn new(ctx: &Context, volume: Option<&Volume>) -> Result<Self> {
        let synthetic;
        let volume = match volume {
            Some(volume) => volume,
            None => {
                synthetic = generate(Synthetic::MarschnerLobb, [64, 64, 64])?;
                &synthetic
            }
        };
        let volume = VolumeTexture::upload(ctx, volume, UploadOptions::default())?;
        let tf = TransferFunction::from_rows(
            &[[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 0.8, 0.6, 0.05]],
            1.0 / 256.0,
        )?;
        let table = TransferTexture::new(ctx, &tf, table_size_for(ctx))?;
        let set = DescriptorSet::new(ctx, &BINDINGS, STAGES, "fill-rate")?;
        let sampled = vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL;
        set.write_image(0, volume.image().view(), volume.sampler().raw(), sampled);
        set.write_image(1, table.image().view(), table.sampler().raw(), sampled);
        Ok(Self {
            ctx: ctx.clone(),
            set,
            _table: table,
            _volume: volume,
        })
    }

    /// Measures one configuration: `frames` frames after `warmup` unmeasured ones.
    #[allow(clippy::too_many_arguments)]
    pub fn measure(
        &self,
        shader: FillShader,
        blend: BlendMode,
        format: TargetFormat,
        (width, height): (u32, u32),
        layers: u32,
        frames: u32,
        warmup: u32,
    ) -> Result<FillRateResult> {
        if layers == 0 || layers > MAX_LAYERS {
            return Err(Error::invalid(format!(
                "--layers {layers} must lie in 1..={MAX_LAYERS}"
            )));
        }
        if frames == 0 {
            return Err(Error::invalid("--frames must be at least 1"));
        }
        let target = RenderTarget::new(&self.ctx, width, height, format)?;
        let formats = [format.vk()];
        let set_layouts = [self.set.layout()];
        let (fragment, set_layouts, set): (_, &[vk::DescriptorSetLayout], _) = match shader {
            FillShader::Trivial => ("bench/fill.frag#trivial", &[], None),
            FillShader::Fetch => ("bench/fill.frag#fetch", &set_layouts, Some(self.set.raw())),
            FillShader::Extremum => (
                "bench/fill.frag#extremum",
                &set_layouts,
                Some(self.set.raw()),
            ),
        };
        let pipeline = Pipeline::graphics(
            &self.ctx,
            &GraphicsDesc {
                push_constant_bytes: push_bytes::<FillPush>(),
                ..GraphicsDesc::new(
                    "bench/layers.vert",
                    fragment,
                    set_layouts,
                    &formats,
                    blend.state(),
                )
            },
        )?;
        let pass = FillPass {
            ctx: &self.ctx,
            pipeline: &pipeline,
            set,
            layers,
            push: FillPush {
                scale: [
                    1.0 / width as f32,
                    1.0 / height as f32,
                    1.0 / layers as f32,
                    1.0,
                ],
            },
        };
        let mut gpu_ms = Vec::new();
        let mut counts = Vec::new();
        for frame in 0..warmup + frames {
            // SAFETY: the pass samples this roofline's own textures and renders into `target`,
            // made here for it.
            let timing =
                unsafe { time_frame(&self.ctx, &target, |cmd, view, _| pass.record(cmd, view))? };
            if frame >= warmup {
                gpu_ms.push(timing.gpu_ms);
                counts.extend(timing.fragments);
            }
        }
        let fragments = u64::from(width) * u64::from(height) * u64::from(layers);
        let fragments_counted = median_count(&counts);
        let gpu_ms = Summary::of(&gpu_ms);
        Ok(FillRateResult {
            shader,
            blend,
            framebuffer: format.name(),
            width,
            height,
            layers,
            fragments,
            fragments_counted,
            gpu_ms,
            fragments_per_s: rate(fragments, gpu_ms.median),
            counted_fragments_per_s: fragments_counted.map(|f| rate(f, gpu_ms.median)),
        })
    }
}

/// Fragments per second of `fragments` in `gpu_ms` milliseconds (0 for no time).
pub fn rate(fragments: u64, gpu_ms: f64) -> f64 {
    if gpu_ms > 0.0 {
        fragments as f64 / (gpu_ms * 1e-3)
    } else {
        0.0
    }
}

/// Measures every configuration of `options`, calling `progress` after each.
pub fn run_fill_rate(
    ctx: &Context,
    options: &FillRateOptions,
    mut progress: impl FnMut(&FillRateResult),
) -> Result<Vec<FillRateResult>> {
    let roofline = FillRate::new(ctx, None)?;
    let mut results = Vec::new();
    for &format in &options.formats {
        for &shader in &options.shaders {
            for &blend in &options.blends {
                let result = roofline.measure(
                    shader,
                    blend,
                    format,
                    (options.width, options.height),
                    options.layers,
                    options.frames,
                    options.warmup,
                )?;
                progress(&result);
                results.push(result);
            }
        }
    }
    Ok(results)
}

/// A table of results, one line each, in M fragments/s.
pub fn format_results(results: &[FillRateResult]) -> String {
    let mut text = String::from(
        "framebuffer  shader   blend   layers   fragments   gpu ms (min/median/max)   M fragments/s\n",
    );
    for r in results {
        text.push_str(&format!(
            "{:<12} {:<8} {:<6} {:>7} {:>11}   {:>7.2} {:>7.2} {:>7.2}   {:>13.1}\n",
            r.framebuffer,
            r.shader.name(),
            r.blend.name(),
            r.layers,
            r.fragments,
            r.gpu_ms.min,
            r.gpu_ms.median,
            r.gpu_ms.max,
            r.fragments_per_s * 1e-6
        ));
    }
    text
}

//! The scene benchmark: a [`SceneRenderer`] renders warm-up frames, then measured frames with
//! the camera optionally orbiting, and each frame's timestamps, fragment count and recording
//! time are summarised.
//!
//! Per-pass GPU time: renderers write a timestamp at the end of each pass (slice3d: `slices`,
//! and `resolve` for MIP/MinIP; halfangle: `eye` and `light`, summed over the slices, and
//! `background`; raycast: `raycast`; raycast-multipass: `entry`, `rays`, `march`, `check`,
//! `resolve`), and each pass's median over the frames is reported.

use serde::Serialize;
use serde_json::{json, Value};

use super::fill_rate::{rate, BlendMode, FillRate, FillShader};
use super::memory::{process_status_kib, MemoryTrend, MemoryUse};
use super::stats::{finite, median_count, Summary};
use dvr::camera::Camera;
use dvr::error::{Error, Result};
use dvr::headless::scene_renderer::{FrameReport, SceneRenderer};
use dvr::output::FloatImage;
use dvr::scene::Scene;
use dvr::volume::Volume;
use dvr::vulkan::Context;

/// How many frames to render and how the camera moves.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BenchOptions {
    /// Measured frames.
    pub frames: u32,
    /// Unmeasured frames before them (shader compilation, caches).
    pub warmup: u32,
    /// Degrees the camera orbits per measured frame about the up axis through its target.
    pub orbit_deg: f64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        Self {
            frames: 10,
            warmup: 2,
            orbit_deg: 0.0,
        }
    }
}

impl BenchOptions {
    pub fn validate(&self) -> Result<()> {
        if self.frames == 0 {
            return Err(Error::invalid("--frames must be at least 1"));
        }
        if !self.orbit_deg.is_finite() {
            return Err(Error::invalid("--orbit must be a finite angle in degrees"));
        }
        Ok(())
    }
}

/// `camera` turned by `degrees` about its up vector through its target (the eye moves, the
/// target and up stay).
pub fn orbit_camera(camera: &Camera, degrees: f64) -> Camera {
    camera.orbited(degrees)
}

/// The slicing bench's efficiency: its fragment rate over the roofline's for the same format,
/// blend state and image size (the `fetch` shader, one 3D fetch and one TF lookup). Both rates
/// are of fragment-shader invocations as the device counts them.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Efficiency {
    pub shader: FillShader,
    pub blend: BlendMode,
    pub roofline_layers: u32,
    pub roofline_fragments_per_s: f64,
    pub fragments_per_s: f64,
    pub efficiency: f64,
}

/// A scene benchmark's frames and their summaries.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneBench {
    pub method: String,
    pub compositing: &'static str,
    pub framebuffer: &'static str,
    pub width: u32,
    pub height: u32,
    pub device: String,
    pub options: BenchOptions,
    /// The measured frames, in order.
    pub frames: Vec<FrameReport>,
    /// GPU time per frame (timestamps), ms.
    pub gpu_ms: Summary,
    /// Submission to fence signalled, ms.
    pub wall_ms: Summary,
    /// CPU time to record the command buffer, us.
    pub cpu_record_us: Summary,
    /// Fragment-shader invocations per frame (median), where the device counts them.
    pub fragments: Option<u64>,
    /// Volume samples per frame (median): slice fragments, or ray segments.
    pub samples: Option<u64>,
    /// Slices per frame (median), for slicing.
    pub slices: Option<u32>,
    /// For slicing: the fragment rate against the roofline.
    pub efficiency: Option<Efficiency>,
    /// Memory after the first measured frame and after the last.
    pub memory: MemoryTrend,
    /// What the scene built on the device (`--report`'s resources and pipelines).
    pub report: dvr::vulkan::ResourceReport,
}

impl SceneBench {
    /// Each pass's median GPU time over the frames, in the order the passes first ran.
    pub fn pass_medians(&self) -> Vec<(&'static str, Summary)> {
        let mut names: Vec<&'static str> = Vec::new();
        for frame in &self.frames {
            for (name, _) in &frame.timing.passes {
                if !names.contains(name) {
                    names.push(name);
                }
            }
        }
        names
            .into_iter()
            .map(|name| {
                let times: Vec<f64> = self
                    .frames
                    .iter()
                    .map(|f| {
                        f.timing
                            .passes
                            .iter()
                            .filter(|(n, _)| *n == name)
                            .map(|(_, ms)| ms)
                            .sum()
                    })
                    .collect();
                (name, Summary::of(&times))
            })
            .collect()
    }

    /// Fragment rate at the median GPU time.
    pub fn fragments_per_s(&self) -> Option<f64> {
        self.fragments.map(|f| rate(f, self.gpu_ms.median))
    }

    /// The JSON object `dvr bench --json` prints (times in ms, recording in us).
    pub fn to_json(&self) -> Value {
        let per_frame: Vec<Value> = self
            .frames
            .iter()
            .map(|f| {
                json!({
                    "gpu_ms": f.timing.gpu_ms,
                    "wall_ms": f.timing.wall_ms,
                    "cpu_record_us": f.timing.cpu_record_us,
                    "fragments": f.timing.fragments,
                })
            })
            .collect();
        json!({
            "method": self.method,
            "compositing": self.compositing,
            "framebuffer": self.framebuffer,
            "width": self.width,
            "height": self.height,
            "device": self.device,
            "frames": self.options.frames,
            "warmup": self.options.warmup,
            "orbit_deg": self.options.orbit_deg,
            "gpu_ms_min": self.gpu_ms.min,
            "gpu_ms_median": self.gpu_ms.median,
            "gpu_ms_max": self.gpu_ms.max,
            "wall_ms_min": self.wall_ms.min,
            "wall_ms_median": self.wall_ms.median,
            "wall_ms_max": self.wall_ms.max,
            "cpu_record_us_min": self.cpu_record_us.min,
            "cpu_record_us_median": self.cpu_record_us.median,
            "cpu_record_us_max": self.cpu_record_us.max,
            "fps_median": finite(1e3 / self.gpu_ms.median),
            "fragments": self.fragments,
            "samples": self.samples,
            "slices": self.slices,
            "fragments_per_s": self.fragments_per_s().and_then(finite),
            "passes": self
                .pass_medians()
                .iter()
                .map(|(name, s)| json!({"name": name, "gpu_ms_median": s.median, "gpu_ms_min": s.min}))
                .collect::<Vec<_>>(),
            "efficiency": self.efficiency.as_ref().map(|e| json!({
                "shader": e.shader.name(),
                "blend": e.blend.name(),
                "roofline_layers": e.roofline_layers,
                "roofline_fragments_per_s": e.roofline_fragments_per_s,
                "fragments_per_s": e.fragments_per_s,
                "efficiency": e.efficiency,
            })),
            "memory": self.memory,
            "report": self.report.to_json(),
            "per_frame": per_frame,
        })
    }

    /// A few lines for people: min/median/max of each measure.
    pub fn summary_text(&self) -> String {
        let o = &self.options;
        let mut text = format!(
            "{} {}x{} {} {} on {}: {} frames after {} warm-up, orbit {} deg/frame\n",
            self.method,
            self.width,
            self.height,
            self.compositing,
            self.framebuffer,
            self.device,
            o.frames,
            o.warmup,
            o.orbit_deg
        );
        let row = |name: &str, s: &Summary, unit: &str| {
            format!(
                "  {name:<12} min {:>10.3}  median {:>10.3}  max {:>10.3} {unit}\n",
                s.min, s.median, s.max
            )
        };
        text.push_str(&row("gpu", &self.gpu_ms, "ms"));
        text.push_str(&row("wall", &self.wall_ms, "ms"));
        text.push_str(&row("cpu record", &self.cpu_record_us, "us"));
        text.push_str(&format!(
            "  {:<12} {:.2} (GPU median)\n",
            "fps",
            1e3 / self.gpu_ms.median
        ));
        for (name, summary) in self.pass_medians() {
            text.push_str(&row(&format!("pass {name}"), &summary, "ms"));
        }
        let count = |v: Option<u64>| v.map_or_else(|| "n/a".to_string(), |v| v.to_string());
        text.push_str(&format!(
            "  {:<12} {}   samples {}{}\n",
            "fragments",
            count(self.fragments),
            count(self.samples),
            self.slices
                .map_or(String::new(), |s| format!("   slices {s}"))
        ));
        text.push_str(&format!(
            "  {:<12} {}\n",
            "memory",
            self.memory.summary_text()
        ));
        if let Some(e) = &self.efficiency {
            text.push_str(&format!(
                "  {:<12} {:.3} = {:.1} / {:.1} M fragments/s (roofline: {} on the scene's volume, {} blend, {} layers)\n",
                "efficiency",
                e.efficiency,
                e.fragments_per_s * 1e-6,
                e.roofline_fragments_per_s * 1e-6,
                e.shader.name(),
                e.blend.name(),
                e.roofline_layers
            ));
        }
        text
    }
}

/// Measured frames and the memory they left behind.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeasuredFrames {
    pub frames: Vec<FrameReport>,
    pub memory: MemoryTrend,
}

/// Renders `options.warmup` frames, then `options.frames` measured ones with the camera
/// turned by `k * orbit_deg` for frame `k`, sampling memory after the first and the last.
pub fn bench_frames(
    renderer: &mut SceneRenderer,
    options: &BenchOptions,
) -> Result<MeasuredFrames> {
    options.validate()?;
    let camera = renderer.scene().camera;
    for _ in 0..options.warmup {
        renderer.render(&camera)?;
    }
    let mut measured = MeasuredFrames::default();
    for k in 0..options.frames {
        let orbit = orbit_camera(&camera, f64::from(k) * options.orbit_deg);
        measured.frames.push(renderer.render(&orbit)?);
        if k == 0 {
            measured.memory.first = MemoryUse::now(renderer.context());
        }
    }
    measured.memory.last = MemoryUse::now(renderer.context());
    measured.memory.peak_resident_kib = process_status_kib("VmHWM");
    Ok(measured)
}

/// Summarises measured frames of `renderer`.
pub fn summarise(
    ctx: &Context,
    renderer: &SceneRenderer,
    options: &BenchOptions,
    MeasuredFrames { frames, memory }: MeasuredFrames,
) -> SceneBench {
    let scene = renderer.scene();
    let times = |f: fn(&FrameReport) -> f64| Summary::of(&frames.iter().map(f).collect::<Vec<_>>());
    let counts = |f: fn(&FrameReport) -> Option<u64>| {
        let values: Vec<u64> = frames.iter().filter_map(f).collect();
        median_count(&values)
    };
    let slices = counts(|f| f.slices.map(u64::from)).and_then(|s| u32::try_from(s).ok());
    SceneBench {
        method: renderer.method().to_string(),
        compositing: scene.render.compositing.name(),
        framebuffer: scene.render.framebuffer.name(),
        width: scene.camera.width,
        height: scene.camera.height,
        device: ctx.device_name(),
        options: *options,
        gpu_ms: times(|f| f.timing.gpu_ms),
        wall_ms: times(|f| f.timing.wall_ms),
        cpu_record_us: times(|f| f.timing.cpu_record_us),
        fragments: counts(|f| f.timing.fragments),
        samples: counts(|f| f.samples),
        slices,
        efficiency: None,
        frames,
        memory,
        report: ctx.resources(),
    }
}

/// Benchmarks `scene` (whose volume is `volume`); returns the summary and the last frame's
/// image. `slice3d` benches also measure the roofline for their efficiency. The method
/// reported is the one that renders (`slice3d` with a `[shadow]` table is `halfangle`).
pub fn bench_scene(
    ctx: &Context,
    scene: &Scene,
    volume: &Volume,
    options: &BenchOptions,
) -> Result<(SceneBench, FloatImage)> {
    let mut renderer = SceneRenderer::new(ctx, scene, volume)?;
    let frames = bench_frames(&mut renderer, options)?;
    let image = renderer.read_image()?;
    let mut bench = summarise(ctx, &renderer, options, frames);
    drop(renderer);
    // Half-angle slicing also draws into a light buffer: its fragments are not the eye's.
    if let (Some(slices), "slice3d") = (bench.slices, bench.method.as_str()) {
        bench.efficiency = slicing_efficiency(ctx, (scene, volume), &bench, slices)?;
    }
    Ok((bench, image))
}

/// The roofline for a slicing bench: the `fetch` shader (`extremum` for MIP and MinIP) on the
/// scene's volume, with the bench's blend state, format and size, as many layers as slices
/// (within 16..=1024), 3 frames after 1 warm-up.
pub fn slicing_efficiency(
    ctx: &Context,
    (scene, volume): (&Scene, &Volume),
    bench: &SceneBench,
    slices: u32,
) -> Result<Option<Efficiency>> {
    let Some(fragments_per_s) = bench.fragments_per_s() else {
        return Ok(None);
    };
    let blend = BlendMode::of_compositing(scene.render.compositing);
    let shader = FillShader::of_compositing(scene.render.compositing);
    let layers = slices.clamp(16, 1024);
    let roofline = FillRate::new(ctx, Some(volume))?.measure(
        shader,
        blend,
        scene.render.framebuffer,
        (scene.camera.width, scene.camera.height),
        layers,
        3,
        1,
    )?;
    // The bench's fragments are the device's count, so compare with the roofline's count.
    let roofline_rate = roofline
        .counted_fragments_per_s
        .unwrap_or(roofline.fragments_per_s);
    let efficiency = if roofline_rate > 0.0 {
        fragments_per_s / roofline_rate
    } else {
        0.0
    };
    Ok(Some(Efficiency {
        shader,
        blend,
        roofline_layers: layers,
        roofline_fragments_per_s: roofline_rate,
        fragments_per_s,
        efficiency,
    }))
}

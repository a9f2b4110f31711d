//! `dvr view`: the interactive viewer, and the first host of dvr's embedding API
//! (docs/EMBEDDING.md). It owns what an engine owns (instance, surface, device, queue,
//! swapchain, frames in flight) and lends them to dvr through
//! `Context::from_host`; the volume is recorded with `Renderer::cmd_draw` into the swapchain's
//! own images, in whatever format the surface prefers (BGRA and sRGB included), over the
//! scene's background and `[[opaque]]` quads.
//!
//! Design notes:
//! - One thread: winit's event loop calls [`app::App`], which records and submits each frame
//!   when the window may be redrawn, so no other thread touches the queue dvr also uses for
//!   its uploads.
//! - Frames in flight ([`frames`]) are paced by fences; each swapchain image has its own
//!   presentation semaphore ([`swapchain`]).
//! - Everything the scene needs is built from it by dvr ([`session`]), and rebuilt when a key,
//!   a resize or the scene file changes it; the device is idle before anything is dropped.
//! - A screenshot is the swapchain image itself, read back and decoded ([`screenshot`]), so a
//!   test under Xvfb sees what the window shows.

mod app;
mod controls;
mod frames;
mod gpu;
mod screenshot;
mod session;
mod swapchain;

use std::path::PathBuf;

use dvr::ash::vk;
use dvr::output::file::{FileFormat, Outputs};
use dvr::scene::{Overrides, Scene};
use dvr::{Error, Result};

pub use swapchain::PresentChoice;

/// What `dvr view` was asked for.
pub struct ViewOptions {
    pub scene: PathBuf,
    /// The window's size instead of the camera's.
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub present: PresentChoice,
    pub frames_in_flight: u32,
    /// Write the last frame here, then exit.
    pub screenshot: Option<PathBuf>,
    /// Frames to render before exiting (`None`: until the window closes).
    pub frames: Option<u64>,
    /// Resize the window to this size at this frame.
    pub resize_at: Vec<(u64, vk::Extent2D)>,
    /// A line of frame times and memory per 50 frames on stderr.
    pub stats: bool,
}

/// Parses `--resize-at`'s `FRAME:WxH`.
pub fn parse_resize_at(text: &str) -> std::result::Result<(u64, vk::Extent2D), String> {
    let bad = || format!("`{text}`: expected FRAME:WIDTHxHEIGHT, e.g. 10:320x200");
    let (frame, size) = text.split_once(':').ok_or_else(bad)?;
    let (width, height) = size.split_once(['x', 'X']).ok_or_else(bad)?;
    let frame = frame.trim().parse().map_err(|_| bad())?;
    let side = |s: &str| {
        s.trim()
            .parse::<u32>()
            .ok()
            .filter(|&n| (1..=16384).contains(&n))
            .ok_or_else(bad)
    };
    Ok((
        frame,
        vk::Extent2D {
            width: side(width)?,
            height: side(height)?,
        },
    ))
}

/// Opens the viewer on `options.scene` and runs it until it is closed, or until its frames
/// are rendered (and the screenshot written).
pub fn run(options: ViewOptions) -> Result<()> {
    if options.frames == Some(0) {
        return Err(Error::invalid("--frames must be at least 1"));
    }
    if !(1..=8).contains(&options.frames_in_flight) {
        return Err(Error::invalid(format!(
            "--frames-in-flight {} must lie in 1..=8",
            options.frames_in_flight
        )));
    }
    if let (Some(frames), Some((at, _))) = (
        options.frames,
        options
            .resize_at
            .iter()
            .find(|(at, _)| Some(*at) >= options.frames),
    ) {
        return Err(Error::invalid(format!(
            "--resize-at frame {at} comes after the last of --frames {frames}"
        )));
    }
    let mut scene = Scene::load(&options.scene)?;
    scene
        .apply(&Overrides {
            width: options.width,
            height: options.height,
            ..Overrides::default()
        })
        .map_err(|e| Error::file(&options.scene, e))?;
    for warning in scene
        .warnings
        .iter()
        .chain(&dvr::headless::unused_settings(&scene))
    {
        eprintln!("dvr: warning: {warning}");
    }
    if !scene.render.method.row().runs_on_gpu() {
        return Err(Error::file(
            &options.scene,
            "the viewer renders on the GPU: method reference has no window (use `dvr render`)",
        ));
    }
    // The screenshot's file is checked (and may overwrite no input) before anything renders.
    let screenshot = options
        .screenshot
        .as_ref()
        .map(|path| {
            let probe = scene.probe_volume()?;
            let inputs = Scene::input_files(Some(&options.scene), &probe);
            Outputs::prepare(&[(path.as_path(), FileFormat::Png)], &inputs)
        })
        .transpose()?;
    let event_loop = winit::event_loop::EventLoop::new().map_err(|e| {
        // winit's OS errors start with the source location that raised them.
        let text = e.to_string();
        let reason = text
            .rsplit_once(".rs:")
            .and_then(|(_, rest)| rest.split_once(": "))
            .map_or(text.as_str(), |(_, reason)| reason);
        Error::invalid(format!(
            "cannot open a display ({}): dvr view needs a window (X11 or Wayland); `dvr render` renders headless",
            reason.trim_end_matches('.')
        ))
    })?;
    let mut app = app::App::new(options, scene, screenshot);
    event_loop
        .run_app(&mut app)
        .map_err(|e| Error::invalid(format!("the window's event loop failed: {e}")))?;
    app.outcome
}

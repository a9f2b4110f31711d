//! The window and its frames: winit's event loop drives one [`Running`] viewer, which turns
//! input into camera and scene changes, watches the scene file, and renders a frame whenever
//! the window may be redrawn (continuously, paced by the present mode).

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

use dvr::ash::vk;
use dvr::error::VkContext;
use dvr::model::{Classification, Compositing, Method};
use dvr::output::file::{FileFormat, Outputs};
use dvr::render::{TargetDesc, TargetView};
use dvr::scene::{Overrides, Scene};
use dvr::target::TargetFormat;
use dvr::vulkan::barrier::cmd_image_barrier;
use dvr::vulkan::{Access, Context};
use dvr::{Error, Result};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::event_loop::ActiveEventLoop;
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

use super::controls::{dragged, resized, zoomed, Drag};
use super::frames::Frames;
use super::gpu::Gpu;
use super::screenshot::Readback;
use super::session::Session;
use super::swapchain::Swapchain;
use super::ViewOptions;

/// How often the scene file is looked at, and the title rewritten.
const WATCH_PERIOD: Duration = Duration::from_millis(250);
/// How long a message stays in the title.
const MESSAGE_TIME: Duration = Duration::from_secs(6);
/// Frames `--screenshot` waits beyond `--frames` for a `--resize-at` size to arrive.
const RESIZE_PATIENCE: u64 = 600;

/// The event loop's handler: the viewer once the window exists, and how it ended.
pub struct App {
    options: ViewOptions,
    /// The scene file as loaded (overrides applied), until the window exists.
    scene: Option<Scene>,
    /// `--screenshot`'s output, prepared before anything was rendered.
    screenshot: Option<Outputs>,
    running: Option<Running>,
    pub outcome: Result<()>,
}

impl App {
    pub fn new(options: ViewOptions, scene: Scene, screenshot: Option<Outputs>) -> Self {
        Self {
            options,
            scene: Some(scene),
            screenshot,
            running: None,
            outcome: Ok(()),
        }
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, error: Error) {
        if self.outcome.is_ok() {
            self.outcome = Err(error);
        }
        self.finish(event_loop);
    }

    /// Stops the loop; the viewer is torn down here, while the window still exists, and any
    /// validation error it caused makes the run fail.
    fn finish(&mut self, event_loop: &ActiveEventLoop) {
        if let Some(running) = self.running.take() {
            let errors = running.validation_errors();
            drop(running);
            if errors > 0 && self.outcome.is_ok() {
                self.outcome = Err(Error::invalid(format!(
                    "the Vulkan validation layer reported {errors} errors"
                )));
            }
        }
        event_loop.exit();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        let Some(scene) = self.scene.take() else {
            return;
        };
        match Running::new(event_loop, &self.options, scene) {
            Ok(running) => self.running = Some(running),
            Err(error) => self.fail(event_loop, error),
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _: WindowId, event: WindowEvent) {
        let Some(running) = self.running.as_mut() else {
            return;
        };
        let step = match event {
            WindowEvent::CloseRequested => Ok(Step::Exit),
            WindowEvent::RedrawRequested => running.redraw(&self.options, &mut self.screenshot),
            other => running.input(other),
        };
        match step {
            Ok(Step::Continue) => {}
            Ok(Step::Exit) => self.finish(event_loop),
            Err(error) => self.fail(event_loop, error),
        }
    }

    fn about_to_wait(&mut self, _: &ActiveEventLoop) {
        if let Some(running) = &self.running {
            if !running.minimized {
                running.window.request_redraw();
            }
        }
    }
}

/// What the loop does after an event.
enum Step {
    Continue,
    Exit,
}

/// The mouse as far as the camera cares.
#[derive(Default)]
struct Pointer {
    drag: Option<Drag>,
    at: Option<(f64, f64)>,
    shift: bool,
}

/// A frame whose image is read back, and what for.
enum Capture {
    /// `--screenshot`: write it and exit.
    Screenshot,
    /// `s`: save it and its scene as `dvr-view-N`.
    Save,
}

/// The open viewer. Fields drop in order: dvr's objects, the frames, the swapchain, the
/// context, then the device and surface, and the window last.
struct Running {
    session: Session,
    frames: Frames,
    swapchain: Swapchain,
    ctx: Context,
    gpu: Gpu,
    window: Window,
    scene_path: PathBuf,
    /// The scene file as last loaded.
    file: Scene,
    /// What is shown: the file's scene with the viewer's changes and camera.
    scene: Scene,
    /// The shading the `l` key turned off.
    shading_off: Option<dvr::scene::Shading>,
    file_stamp: Option<(SystemTime, u64)>,
    pointer: Pointer,
    frame: u64,
    recreate: bool,
    minimized: bool,
    /// `--resize-at`'s size still to arrive.
    pending_size: Option<vk::Extent2D>,
    capture: Option<Capture>,
    message: Option<(String, Instant)>,
    watched_at: Instant,
    gpu_ms: Vec<f64>,
    frame_ms: Vec<f64>,
    last_frame: Option<Instant>,
    stats: bool,
    present: super::swapchain::PresentChoice,
}

impl Drop for Running {
    fn drop(&mut self) {
        // Nothing may be destroyed while a frame still uses it.
        let _ = self.gpu.wait_idle();
    }
}

impl Running {
    fn new(event_loop: &ActiveEventLoop, options: &ViewOptions, file: Scene) -> Result<Self> {
        let (width, height) = (file.camera.width, file.camera.height);
        let attributes = Window::default_attributes()
            .with_title("dvr view")
            .with_inner_size(PhysicalSize::new(width, height));
        let window = event_loop
            .create_window(attributes)
            .map_err(|e| Error::invalid(format!("cannot open a window: {e}")))?;
        let gpu = Gpu::new(&window)?;
        let ctx = gpu.context()?;
        let mut scene = file.clone();
        if scene.render.tolerance.is_some() {
            let (volume, _) = dvr::headless::load_volume_for(&scene, Some(&ctx))?;
            crate::tolerance::choose_for_tolerance(Some(&ctx), &mut scene, &volume)?;
        }
        let swapchain = Swapchain::new(
            &gpu,
            vk::Extent2D { width, height },
            options.present,
            vk::SwapchainKHR::null(),
        )?;
        let extent = swapchain.extent;
        scene.camera = resized(&scene.camera, extent.width, extent.height);
        let desc = target_desc(&swapchain, options.frames_in_flight);
        let session = Session::new(&ctx, &scene, desc)?;
        let frames = Frames::new(&gpu, &ctx, options.frames_in_flight)?;
        eprintln!(
            "dvr view: {} on {}, swapchain {:?} {}x{}, {:?}, {} frames in flight",
            options.scene.display(),
            ctx.device_name(),
            swapchain.format,
            extent.width,
            extent.height,
            swapchain.present_mode,
            options.frames_in_flight
        );
        if let Some(warning) = session.warning() {
            eprintln!("dvr: warning: {warning}");
        }
        let mut running = Self {
            session,
            frames,
            swapchain,
            ctx,
            gpu,
            window,
            scene_path: options.scene.clone(),
            file_stamp: stamp(&options.scene),
            file,
            scene,
            shading_off: None,
            pointer: Pointer::default(),
            frame: 0,
            recreate: false,
            minimized: false,
            pending_size: None,
            capture: None,
            message: None,
            watched_at: Instant::now(),
            gpu_ms: Vec::new(),
            frame_ms: Vec::new(),
            last_frame: None,
            stats: options.stats,
            present: options.present,
        };
        running.update_title();
        Ok(running)
    }

    fn validation_errors(&self) -> u64 {
        self.gpu.validation_errors()
    }

    /// Renders the next frame, after what the options schedule for it.
    fn redraw(&mut self, options: &ViewOptions, screenshot: &mut Option<Outputs>) -> Result<Step> {
        if let Some(&(_, size)) = options.resize_at.iter().find(|(at, _)| *at == self.frame) {
            // The size arrives as a Resized event (now or later); frames go on meanwhile.
            let _ = self
                .window
                .request_inner_size(PhysicalSize::new(size.width, size.height));
            self.pending_size = Some(size);
        }
        if self.pending_size == Some(self.swapchain.extent) {
            self.pending_size = None;
        }
        if self.watched_at.elapsed() >= WATCH_PERIOD {
            self.watched_at = Instant::now();
            self.watch_file();
            self.update_title();
        }
        if self.recreate {
            self.recreate_swapchain()?;
        }
        if self.minimized {
            return Ok(Step::Continue);
        }
        let last = options.frames.is_some_and(|n| self.frame + 1 >= n);
        let settled = self.pending_size.is_none();
        if let Some(n) = options.frames {
            if self.frame >= n + RESIZE_PATIENCE {
                let size = self.pending_size.unwrap_or(self.swapchain.extent);
                return Err(Error::invalid(format!(
                    "the window did not take the size {}x{} of --resize-at",
                    size.width, size.height
                )));
            }
        }
        if last && settled && screenshot.is_some() {
            self.capture = Some(Capture::Screenshot);
        }
        let captured = self.draw_frame()?;
        match captured {
            Some((Capture::Screenshot, readback)) => {
                let png = readback.png()?;
                if let Some(outputs) = screenshot.take() {
                    let destination = outputs.files()[0].describe();
                    outputs.commit(&[png])?;
                    eprintln!(
                        "dvr view: frame {} at {}x{} -> {destination}",
                        self.frame, self.swapchain.extent.width, self.swapchain.extent.height
                    );
                }
                return Ok(Step::Exit);
            }
            Some((Capture::Save, readback)) => self.save(&readback),
            None => {}
        }
        Ok(if last && settled && screenshot.is_none() {
            Step::Exit
        } else {
            Step::Continue
        })
    }

    /// Records, submits and presents one frame; returns the image it read back, if asked to.
    fn draw_frame(&mut self) -> Result<Option<(Capture, Readback)>> {
        let slots = self.frames.slots.len();
        let index = (self.frame % slots as u64) as usize;
        if let Some(ms) = self.frames.wait(index)? {
            self.gpu_ms.push(ms);
        }
        let acquired = self.frames.slots[index].acquired;
        let Some(image_index) = self.swapchain.acquire(acquired)? else {
            self.recreate = true;
            return Ok(None);
        };
        let capture = self.capture.take();
        let readback = capture
            .as_ref()
            .map(|_| Readback::new(&self.ctx, self.swapchain.format, self.swapchain.extent))
            .transpose()?;
        let device = &self.gpu.device;
        let slot = &self.frames.slots[index];
        let image = self.swapchain.images[image_index as usize];
        let target = TargetView {
            image,
            view: self.swapchain.views[image_index as usize],
            format: self.swapchain.format,
            extent: self.swapchain.extent,
            region: None,
            depth: None,
        };
        let cmd = slot.cmd;
        // SAFETY: the slot's last frame completed (waited above); the image was acquired and
        // is written only after the acquire semaphore (the submission waits on it); frames
        // are submitted in the order they are recorded, each one.
        unsafe {
            device.reset_fences(&[slot.fence]).vk("vkResetFences")?;
            device
                .begin_command_buffer(
                    cmd,
                    &vk::CommandBufferBeginInfo::default()
                        .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
                )
                .vk("vkBeginCommandBuffer")?;
            slot.timestamps.cmd_reset(cmd);
            slot.timestamps
                .cmd_write(cmd, 0, vk::PipelineStageFlags2::TOP_OF_PIPE);
            cmd_image_barrier(
                device,
                cmd,
                image,
                (Access::Acquired, Access::ColorAttachment),
            );
            self.session
                .cmd_record(cmd, index, &target, &self.scene.camera)?;
            slot.timestamps
                .cmd_write(cmd, 1, vk::PipelineStageFlags2::BOTTOM_OF_PIPE);
            match &readback {
                Some(readback) => {
                    cmd_image_barrier(
                        device,
                        cmd,
                        image,
                        (Access::ColorAttachment, Access::TransferRead),
                    );
                    readback.cmd_copy(device, cmd, image);
                    cmd_image_barrier(device, cmd, image, (Access::TransferRead, Access::Present));
                }
                None => cmd_image_barrier(
                    device,
                    cmd,
                    image,
                    (Access::ColorAttachment, Access::Present),
                ),
            }
            device.end_command_buffer(cmd).vk("vkEndCommandBuffer")?;
            let waits = [vk::SemaphoreSubmitInfo::default()
                .semaphore(acquired)
                .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
            let signals = [vk::SemaphoreSubmitInfo::default()
                .semaphore(self.swapchain.rendered[image_index as usize])
                .stage_mask(vk::PipelineStageFlags2::ALL_COMMANDS)];
            let cmds = [vk::CommandBufferSubmitInfo::default().command_buffer(cmd)];
            let submit = vk::SubmitInfo2::default()
                .wait_semaphore_infos(&waits)
                .command_buffer_infos(&cmds)
                .signal_semaphore_infos(&signals);
            device
                .queue_submit2(self.gpu.queue, &[submit], slot.fence)
                .vk("vkQueueSubmit2")?;
        }
        self.frames.slots[index].submitted = true;
        if !self.swapchain.present(self.gpu.queue, image_index)? {
            self.recreate = true;
        }
        self.frame += 1;
        let now = Instant::now();
        if let Some(last) = self.last_frame.replace(now) {
            self.frame_ms.push((now - last).as_secs_f64() * 1e3);
        }
        if self.stats && self.frame % 50 == 0 {
            self.print_stats();
        }
        // The title and --stats look at the last 50 frames at most.
        for times in [&mut self.gpu_ms, &mut self.frame_ms] {
            if times.len() > 1000 {
                times.drain(..900);
            }
        }
        match (capture, readback) {
            (Some(capture), Some(readback)) => {
                // The copy is in this frame: wait for it.
                if let Some(ms) = self.frames.wait(index)? {
                    self.gpu_ms.push(ms);
                }
                self.frames.slots[index].submitted = false;
                Ok(Some((capture, readback)))
            }
            _ => Ok(None),
        }
    }

    /// Makes a swapchain for the window's size, and the renderer for it.
    fn recreate_swapchain(&mut self) -> Result<()> {
        let size = self.window.inner_size();
        if size.width == 0 || size.height == 0 {
            self.minimized = true;
            return Ok(());
        }
        self.gpu.wait_idle()?;
        let extent = vk::Extent2D {
            width: size.width,
            height: size.height,
        };
        let swapchain = Swapchain::new(&self.gpu, extent, self.present, self.swapchain.handle)?;
        self.swapchain = swapchain;
        let extent = self.swapchain.extent;
        self.scene.camera = resized(&self.scene.camera, extent.width, extent.height);
        let desc = target_desc(&self.swapchain, self.frames.slots.len() as u32);
        self.session.update(&self.scene, desc)?;
        self.recreate = false;
        self.minimized = false;
        Ok(())
    }

    /// Handles an input event.
    fn input(&mut self, event: WindowEvent) -> Result<Step> {
        match event {
            WindowEvent::Resized(size) => {
                self.minimized = size.width == 0 || size.height == 0;
                self.recreate = true;
            }
            WindowEvent::ModifiersChanged(modifiers) => {
                self.pointer.shift = modifiers.state().shift_key();
            }
            WindowEvent::MouseInput { state, button, .. } => {
                self.pointer.drag = match (state, button) {
                    (ElementState::Pressed, MouseButton::Left) if self.pointer.shift => {
                        Some(Drag::Pan)
                    }
                    (ElementState::Pressed, MouseButton::Left) => Some(Drag::Orbit),
                    (ElementState::Pressed, MouseButton::Middle) => Some(Drag::Pan),
                    (ElementState::Released, _) => None,
                    _ => self.pointer.drag,
                };
            }
            WindowEvent::CursorMoved { position, .. } => {
                let at = (position.x, position.y);
                if let (Some(drag), Some(from)) = (self.pointer.drag, self.pointer.at) {
                    self.scene.camera =
                        dragged(&self.scene.camera, drag, (at.0 - from.0, at.1 - from.1));
                }
                self.pointer.at = Some(at);
            }
            WindowEvent::CursorLeft { .. } => self.pointer.at = None,
            WindowEvent::MouseWheel { delta, .. } => {
                let notches = match delta {
                    MouseScrollDelta::LineDelta(_, y) => f64::from(y),
                    MouseScrollDelta::PixelDelta(p) => p.y / 50.0,
                };
                self.scene.camera = zoomed(&self.scene.camera, notches);
            }
            // Synthetic presses are winit's for keys already down when the window gains
            // focus: not a press of the user's in this window.
            WindowEvent::KeyboardInput {
                event,
                is_synthetic: false,
                ..
            } if event.state == ElementState::Pressed => {
                return self.key(&event.logical_key, event.repeat);
            }
            _ => {}
        }
        Ok(Step::Continue)
    }

    /// The viewer's keys (README.md).
    fn key(&mut self, key: &Key, repeat: bool) -> Result<Step> {
        let name = match key {
            Key::Named(NamedKey::Escape) => return Ok(Step::Exit),
            Key::Character(c) => c.to_lowercase(),
            _ => return Ok(Step::Continue),
        };
        if repeat && !matches!(name.as_str(), "[" | "]") {
            return Ok(Step::Continue);
        }
        let scene = self.scene.clone();
        match name.as_str() {
            "q" => return Ok(Step::Exit),
            "r" => {
                let extent = self.swapchain.extent;
                self.scene.camera = resized(&self.file.camera, extent.width, extent.height);
            }
            "m" => {
                let current = scene.render.method;
                let gpu: Vec<Method> = Method::ALL
                    .into_iter()
                    .filter(|m| m.row().runs_on_gpu())
                    .collect();
                self.cycle(&gpu, current, |m| Overrides {
                    method: Some(m.name().to_owned()),
                    ..Overrides::default()
                })?;
            }
            "c" => self.cycle(&Compositing::ALL, scene.render.compositing, |c| Overrides {
                compositing: Some(c.name().to_owned()),
                ..Overrides::default()
            })?,
            "k" => self.cycle(&Classification::ALL, scene.classification, |c| Overrides {
                classification: Some(c.name().to_owned()),
                ..Overrides::default()
            })?,
            "f" => self.cycle(&TargetFormat::ALL, scene.render.framebuffer, |f| {
                Overrides {
                    framebuffer: Some(f.name().to_owned()),
                    ..Overrides::default()
                }
            })?,
            "l" => {
                let mut next = scene;
                match next.shading.take() {
                    Some(shading) => self.shading_off = Some(shading),
                    None => {
                        next.shading =
                            Some(self.shading_off.or(self.file.shading).unwrap_or_default())
                    }
                }
                self.show(next)?;
            }
            "[" | "]" => {
                let step = self.scene.render.sampling.step(self.session.half_extent());
                let step = if name == "[" {
                    step / 1.25
                } else {
                    step * 1.25
                };
                let mut next = scene;
                match next.apply(&Overrides {
                    step: Some(step),
                    ..Overrides::default()
                }) {
                    Ok(()) => self.show(next)?,
                    Err(e) => self.tell(format!("step {step}: {e}")),
                }
            }
            "s" => self.capture = Some(Capture::Save),
            _ => {}
        }
        self.update_title();
        Ok(Step::Continue)
    }

    /// Switches to the value after `current` in `all` that builds, through `overrides`.
    fn cycle<T: Copy + PartialEq + std::fmt::Display>(
        &mut self,
        all: &[T],
        current: T,
        overrides: impl Fn(T) -> Overrides,
    ) -> Result<()> {
        let start = all.iter().position(|&v| v == current).unwrap_or(0);
        let mut refused = Vec::new();
        for offset in 1..all.len() {
            let value = all[(start + offset) % all.len()];
            let mut next = self.scene.clone();
            let applied = next
                .apply(&overrides(value))
                .and_then(|()| self.try_show(&next));
            match applied {
                Ok(()) => {
                    self.scene = next;
                    for skipped in refused {
                        eprintln!("dvr view: skipped {skipped}");
                    }
                    return Ok(());
                }
                Err(e @ (Error::DeviceLost { .. } | Error::Vulkan { .. })) => return Err(e),
                Err(e) => refused.push(format!("{value}: {e}")),
            }
        }
        self.tell(refused.join("; "));
        Ok(())
    }

    /// Shows `next`, or says why it cannot be and keeps the current scene.
    fn show(&mut self, next: Scene) -> Result<()> {
        match self.try_show(&next) {
            Ok(()) => {
                self.scene = next;
                Ok(())
            }
            Err(e @ (Error::DeviceLost { .. } | Error::Vulkan { .. })) => Err(e),
            Err(e) => {
                self.tell(e.to_string());
                Ok(())
            }
        }
    }

    fn try_show(&mut self, next: &Scene) -> Result<()> {
        self.gpu.wait_idle()?;
        let desc = target_desc(&self.swapchain, self.frames.slots.len() as u32);
        self.session.update(next, desc)?;
        if let Some(warning) = self.session.warning() {
            eprintln!("dvr: warning: {warning}");
        }
        Ok(())
    }

    /// Reloads the scene file when it changed: what changed in the file replaces what is
    /// shown, the rest (the viewer's camera and keys) stays; a file that does not load keeps
    /// the last good scene, and says why.
    fn watch_file(&mut self) {
        let now = stamp(&self.scene_path);
        if now == self.file_stamp || now.is_none() {
            return;
        }
        self.file_stamp = now;
        let loaded = Scene::load(&self.scene_path).and_then(|new| {
            let mut next = merged(&self.scene, &self.file, &new);
            if next.render.tolerance.is_some() {
                let (volume, _) = dvr::headless::load_volume_for(&next, Some(&self.ctx))?;
                crate::tolerance::choose_for_tolerance(Some(&self.ctx), &mut next, &volume)?;
            }
            let extent = self.swapchain.extent;
            next.camera = resized(&next.camera, extent.width, extent.height);
            Ok((new, next))
        });
        match loaded {
            Ok((new, next)) => match self.try_show(&next) {
                Ok(()) => {
                    for warning in &new.warnings {
                        eprintln!("dvr: warning: {warning}");
                    }
                    self.file = new;
                    self.scene = next;
                    self.tell("reloaded".to_owned());
                }
                Err(e) => self.tell(e.to_string()),
            },
            Err(e) => self.tell(e.to_string()),
        }
    }

    /// Saves the captured frame as `dvr-view-N.png` and its scene as `dvr-view-N.toml`.
    fn save(&mut self, readback: &Readback) {
        let saved = (|| -> Result<String> {
            let base = (1..)
                .map(|n| PathBuf::from(format!("dvr-view-{n}")))
                .find(|base| {
                    // A name taken by a link (even a dangling one) counts as taken.
                    let free = |p: PathBuf| std::fs::symlink_metadata(p).is_err();
                    free(base.with_extension("png")) && free(base.with_extension("toml"))
                })
                .unwrap_or_else(|| PathBuf::from("dvr-view"));
            let (png, toml) = (base.with_extension("png"), base.with_extension("toml"));
            let outputs = Outputs::prepare(
                &[
                    (png.as_path(), FileFormat::Png),
                    (toml.as_path(), FileFormat::Toml),
                ],
                &[self.scene_path.as_path()],
            )?;
            outputs.commit(&[readback.png()?, self.scene.to_toml().into_bytes()])?;
            Ok(format!("saved {} and {}", png.display(), toml.display()))
        })();
        match saved {
            Ok(message) => self.tell(message),
            Err(e) => self.tell(format!("cannot save: {e}")),
        }
    }

    /// Puts `message` in the title for a while, and on stderr.
    fn tell(&mut self, message: String) {
        eprintln!("dvr view: {message}");
        self.message = Some((message, Instant::now()));
        self.update_title();
    }

    fn update_title(&mut self) {
        let scene = &self.scene;
        let render = &scene.render;
        let step = render.sampling.step(self.session.half_extent());
        let name = self
            .scene_path
            .file_name()
            .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
        // What changes most, first: window managers cut long titles at the end.
        let mut title = format!("dvr view: {name} | {}", self.session.renderer().method());
        if let Some(ms) = self.gpu_ms.last() {
            title.push_str(&format!(" {ms:.1} ms GPU"));
        }
        title.push_str(&format!(
            " | {} {} {} step {step:.5}{}",
            render.compositing,
            scene.classification,
            render.framebuffer,
            if scene.shading.is_some() {
                " shaded"
            } else {
                ""
            },
        ));
        if let Some((message, at)) = &self.message {
            if at.elapsed() < MESSAGE_TIME {
                title.push_str(&format!(" | {message}"));
            }
        }
        self.window.set_title(&title);
    }

    /// `--stats`: a line per 50 frames with the medians of the last 50.
    fn print_stats(&self) {
        let median = |values: &[f64]| {
            let mut recent: Vec<f64> = values.iter().rev().take(50).copied().collect();
            recent.sort_by(f64::total_cmp);
            recent.get(recent.len() / 2).copied().unwrap_or(f64::NAN)
        };
        let extent = self.swapchain.extent;
        eprintln!(
            "dvr view: frame {} {}x{} {}: GPU {:.2} ms, frame {:.2} ms (medians of the last 50), rss {} KiB",
            self.frame,
            extent.width,
            extent.height,
            self.session.renderer().method(),
            median(&self.gpu_ms),
            median(&self.frame_ms),
            resident_kib().map_or_else(|| "?".to_owned(), |k| k.to_string()),
        );
    }
}

/// The description of the swapchain's images as render targets.
fn target_desc(swapchain: &Swapchain, frames_in_flight: u32) -> TargetDesc {
    TargetDesc {
        color_format: swapchain.format,
        depth_format: None,
        samples: vk::SampleCountFlags::TYPE_1,
        extent: swapchain.extent,
        frames_in_flight,
        host_scope: None,
    }
}

/// `shown` after the scene file changed from `old` to `new`: each table that changed in the
/// file takes the file's value; the rest keeps what the viewer shows.
fn merged(shown: &Scene, old: &Scene, new: &Scene) -> Scene {
    let mut next = shown.clone();
    if (&new.volume, new.window) != (&old.volume, old.window) {
        next.volume = new.volume.clone();
        next.window = new.window;
    }
    if new.transfer != old.transfer {
        next.transfer = new.transfer.clone();
    }
    if (new.classification, new.classified_format) != (old.classification, old.classified_format) {
        next.classification = new.classification;
        next.classified_format = new.classified_format;
    }
    if new.camera != old.camera {
        next.camera = new.camera;
    }
    if new.render != old.render {
        next.render = new.render.clone();
    }
    if new.shading != old.shading {
        next.shading = new.shading;
    }
    if new.shadow != old.shadow {
        next.shadow = new.shadow;
    }
    if new.opaque != old.opaque {
        next.opaque = new.opaque.clone();
    }
    next.warnings = new.warnings.clone();
    next.base_dir = new.base_dir.clone();
    next
}

/// The file's modification time and length, to notice edits (editors that replace the file
/// change both or either).
fn stamp(path: &Path) -> Option<(SystemTime, u64)> {
    let meta = std::fs::metadata(path).ok()?;
    Some((meta.modified().ok()?, meta.len()))
}

/// The process's resident memory (Linux), for `--stats`.
fn resident_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

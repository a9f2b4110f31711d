//! Targets as an engine has them (docs/EMBEDDING.md, "Targets"): a region of a larger image, a
//! resize without a rebuild, a multisampled colour image, and the last pass recorded inside a
//! rendering scope the host began. Each is held to the same renderer drawing a whole,
//! single-sampled target of the region's size in scopes of its own, which tests/opaque.rs and
//! the methods' tests hold to the CPU reference.
//!
//! Every method takes part, with the host's depth (its `[[opaque]]` quads) where the case
//! allows, and each compositing path of the slicers: straight onto the target (`over`),
//! through an accumulation image (`under`), through an extremum image (`mip`).

mod common;

use ash::vk;
use common::{assert_images_close, with_context, Bounds};
use dvr::camera::Camera;
use dvr::headless::offscreen::cmd_clear_target;
use dvr::headless::opaque_scene::{OpaqueScene, DEPTH_FORMAT};
use dvr::headless::scene_renderer::{build_renderer, frame_settings};
use dvr::model::{Compositing, Method};
use dvr::output::FloatImage;
use dvr::render::{HostScope, Renderer, TargetDesc, TargetView};
use dvr::scene::Scene;
use dvr::target::{RenderTarget, TargetFormat};
use dvr::transfer::texture::{table_size_for, TransferTexture};
use dvr::view::DepthDirection;
use dvr::volume::texture::{UploadOptions, VolumeTexture};
use dvr::vulkan::barrier::{cmd_image_barrier, image_barrier};
use dvr::vulkan::{Access, Context, Image, ImageDesc};

/// The renderers' target format.
const FORMAT: TargetFormat = TargetFormat::Rgba16F;
/// What the host's image holds outside the region: nothing the volume may write over.
const MARKER: [f64; 3] = [1.0, 0.0, 1.0];

/// The methods and compositing paths, each with the scene text it adds.
const CASES: [(Method, Compositing, &str); 7] = [
    (Method::Slice3d, Compositing::Over, ""),
    (Method::Slice3d, Compositing::Under, ""),
    (Method::Slice3d, Compositing::Mip, ""),
    (Method::Slice2d, Compositing::Over, ""),
    (
        Method::HalfAngle,
        Compositing::Under,
        "[shadow]\nlight_dir = [-0.3, -1.0, -0.2]\nlight_resolution = [96, 96]\n",
    ),
    (Method::Raycast, Compositing::Under, ""),
    (Method::RaycastMultipass, Compositing::Under, ""),
];

/// The same pipelines on the same device draw the same pixels wherever the region lies; what
/// may differ is the framebuffer's rounding (RGBA16F: 2^-11 relative, under 1e-3 on values up
/// to 1) and, for the region, a rasterizer's tie-breaking at the proxy's edges on a few pixels.
const SAME: Bounds = Bounds {
    threshold: 2e-3,
    max_failing_pixels: 4,
    rmse: 5e-4,
    alpha: true,
};

type Case = (Method, Compositing, &'static str);

/// The embedding example's scene rendered by `case`'s method, with its quads or none.
fn scene((method, compositing, extra): Case, quads: bool) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/scenes/embed.toml");
    let mut text = std::fs::read_to_string(&path).expect("the embedding scene");
    if !quads {
        text.truncate(text.find("\n[[opaque]]").expect("quads"));
    }
    text.push('\n');
    text.push_str(extra);
    let mut scene = Scene::parse(&text, path.parent().expect("dir"), &path).expect("scene");
    scene.render.method = method;
    scene.render.compositing = compositing;
    scene.render.framebuffer = FORMAT;
    scene
}

fn extent([width, height]: [u32; 2]) -> vk::Extent2D {
    vk::Extent2D { width, height }
}

fn name(case: Case) -> String {
    format!("{:?}-{:?}", case.0, case.1).to_lowercase()
}

/// A host: the scene's textures, its quads for an image of `image` pixels, and a renderer.
struct Host {
    ctx: Context,
    scene: Scene,
    _texture: VolumeTexture,
    _table: TransferTexture,
    quads: Option<OpaqueScene>,
    renderer: Box<dyn Renderer>,
}

impl Host {
    /// A renderer for `desc` (its depth format set when the scene has quads).
    fn new(ctx: &Context, scene: Scene, image: [u32; 2], desc: TargetDesc) -> Self {
        let volume = scene.load_volume().expect("volume");
        let texture = VolumeTexture::upload(ctx, &volume, UploadOptions::default()).expect("up");
        let table = TransferTexture::new(ctx, &scene.transfer, table_size_for(ctx)).expect("tf");
        let desc = TargetDesc {
            depth_format: (!scene.opaque.is_empty()).then_some(DEPTH_FORMAT),
            ..desc
        };
        let (renderer, _) = build_renderer(ctx, &scene, (&texture, &table), &desc).expect("build");
        let mut host = Self {
            ctx: ctx.clone(),
            scene,
            _texture: texture,
            _table: table,
            quads: None,
            renderer,
        };
        host.resize_image(image);
        host
    }

    /// The host's quads and depth buffer for an image of `image` pixels.
    fn resize_image(&mut self, image: [u32; 2]) {
        let target = (FORMAT.vk(), self.renderer.target().samples);
        self.quads = (!self.scene.opaque.is_empty()).then(|| {
            let size = extent(image);
            OpaqueScene::for_target(
                &self.ctx,
                &self.scene.opaque,
                target,
                size,
                DepthDirection::Reversed,
            )
            .expect("quads")
        });
    }

    /// The scene's camera at the region's size.
    fn camera(&self) -> Camera {
        let extent = self.renderer.target().extent;
        Camera {
            width: extent.width,
            height: extent.height,
            ..self.scene.camera
        }
    }

    /// Frame 0 prepared for the region's size.
    fn prepare(&mut self) {
        let settings = frame_settings(&self.scene, &self.camera());
        // SAFETY: every earlier frame of this renderer was submitted and waited for.
        unsafe { self.renderer.prepare(0, &settings) }.expect("prepare");
    }

    /// Clears the whole image to the marker, then clears `target`'s region to the background
    /// and draws the quads there; returns the target with the host's depth (read-only).
    ///
    /// # Safety
    /// `cmd` records outside a rendering scope; `target`'s image is in
    /// `COLOR_ATTACHMENT_OPTIMAL`, single-sampled, of the quads' image size.
    unsafe fn cmd_host_scene(&self, cmd: vk::CommandBuffer, target: &TargetView) -> TargetView {
        let device = self.ctx.device();
        let whole = TargetView {
            region: None,
            ..*target
        };
        let background = self.scene.render.background;
        // SAFETY: upheld by the caller.
        unsafe {
            cmd_clear_target(device, cmd, &whole, MARKER);
            cmd_image_barrier(
                device,
                cmd,
                target.image,
                (Access::ColorAttachment, Access::ColorAttachment),
            );
            match &self.quads {
                Some(quads) => {
                    let clip_from_box = frame_settings(&self.scene, &self.camera())
                        .view
                        .clip_from_box();
                    quads.cmd_draw(cmd, target, background, clip_from_box)
                }
                None => {
                    cmd_clear_target(device, cmd, target, background);
                    *target
                }
            }
        }
    }

    /// Renders frame 0 into `image` (the region `region` of it, or all of it) with the
    /// renderer's own scopes, and reads the image back.
    fn render(&mut self, image: &RenderTarget, region: Option<vk::Rect2D>) -> FloatImage {
        self.render_with(image, region, |host, cmd, target| {
            // SAFETY: the renderer's textures and the target outlive the wait.
            unsafe { host.renderer.cmd_draw(cmd, 0, target, None) }
        })
    }

    /// Renders frame 0 as `record` records the volume after the host's scene.
    fn render_with(
        &mut self,
        image: &RenderTarget,
        region: Option<vk::Rect2D>,
        record: impl FnOnce(&Self, vk::CommandBuffer, &TargetView) -> dvr::Result<()>,
    ) -> FloatImage {
        self.prepare();
        let view = TargetView {
            region,
            ..image.view()
        };
        self.ctx
            .submit_and_wait(|cmd| {
                let device = self.ctx.device();
                // SAFETY: `cmd` records outside a scope; everything used outlives the wait.
                unsafe {
                    cmd_image_barrier(
                        device,
                        cmd,
                        view.image,
                        (Access::Reused, Access::ColorAttachment),
                    );
                    let target = self.cmd_host_scene(cmd, &view);
                    record(self, cmd, &target)
                }
            })
            .expect("frame");
        image
            .read_back(&self.ctx, Access::ColorAttachment)
            .expect("read back")
    }
}

/// `image`'s pixels inside `region`.
fn crop(image: &FloatImage, region: vk::Rect2D) -> FloatImage {
    let (x0, y0) = (region.offset.x as u32, region.offset.y as u32);
    let vk::Extent2D { width, height } = region.extent;
    let pixels = (y0..y0 + height)
        .flat_map(|y| (x0..x0 + width).map(move |x| (x, y)))
        .map(|(x, y)| image.pixels[(y * image.width + x) as usize])
        .collect();
    FloatImage {
        width,
        height,
        pixels,
    }
}

/// The pixels outside `region` that are not the marker (alpha 0).
fn overwritten_outside(image: &FloatImage, region: vk::Rect2D) -> usize {
    let inside = |x: u32, y: u32| {
        let (x, y) = (x as i32, y as i32);
        x >= region.offset.x
            && y >= region.offset.y
            && x < region.offset.x + region.extent.width as i32
            && y < region.offset.y + region.extent.height as i32
    };
    let marker = [MARKER[0] as f32, MARKER[1] as f32, MARKER[2] as f32, 0.0];
    (0..image.height)
        .flat_map(|y| (0..image.width).map(move |x| (x, y)))
        .filter(|&(x, y)| !inside(x, y) && image.pixels[(y * image.width + x) as usize] != marker)
        .count()
}

fn target(ctx: &Context, [width, height]: [u32; 2]) -> RenderTarget {
    RenderTarget::new(ctx, width, height, FORMAT).expect("target")
}

/// A region of a larger image draws what a whole target of its size does, and nothing outside
/// it: the quads' depth, fetched at the region's pixels, and every intermediate image (of the
/// region's size) line up with the host's image.
#[test]
fn a_region_of_a_larger_image_draws_what_a_whole_target_of_its_size_does() {
    with_context(|ctx| {
        let (image, size) = ([72, 60], [48, 36]);
        let region = vk::Rect2D {
            offset: vk::Offset2D { x: 13, y: 9 },
            extent: extent(size),
        };
        let (big, small) = (target(ctx, image), target(ctx, size));
        for case in CASES {
            let desc = TargetDesc::offscreen(FORMAT.vk(), size[0], size[1]);
            let mut host = Host::new(ctx, scene(case, true), image, desc);
            let in_region = host.render(&big, Some(region));
            let mut alone = Host::new(ctx, scene(case, true), size, desc);
            let whole = alone.render(&small, None);
            let name = format!("targets-region-{}", name(case));
            assert_images_close(&name, &crop(&in_region, region), &whole, &SAME);
            assert_eq!(
                overwritten_outside(&in_region, region),
                0,
                "{name}: pixels outside the region were written"
            );
        }
    });
}

/// After `resize` a renderer draws what one built at the new size does, and back at the old
/// size what it drew before; a target of the old size is then refused.
#[test]
fn a_resized_renderer_draws_what_one_built_at_the_new_size_does() {
    with_context(|ctx| {
        let (first, second) = ([40, 32], [56, 44]);
        let (first_target, second_target) = (target(ctx, first), target(ctx, second));
        for case in CASES {
            let name = format!("targets-resize-{}", name(case));
            let desc = |[w, h]: [u32; 2]| TargetDesc::offscreen(FORMAT.vk(), w, h);
            let mut host = Host::new(ctx, scene(case, true), first, desc(first));
            let before = host.render(&first_target, None);

            host.renderer.resize(extent(second)).expect("resize");
            // Frames prepared before the resize are for the old extent: prepared again.
            let new = second_target.view();
            // SAFETY: refused before anything is recorded.
            let stale = unsafe {
                host.renderer
                    .cmd_draw(vk::CommandBuffer::null(), 0, &new, None)
            };
            let message = stale.expect_err("a frame prepared before").to_string();
            assert!(
                message.contains("prepare was not called"),
                "{name}: {message}"
            );
            host.resize_image(second);
            let resized = host.render(&second_target, None);
            let mut fresh = Host::new(ctx, scene(case, true), second, desc(second));
            let built = fresh.render(&second_target, None);
            assert_images_close(&format!("{name}-grown"), &resized, &built, &SAME);

            host.prepare();
            let old = first_target.view();
            // SAFETY: refused before anything is recorded.
            let refused = unsafe {
                host.renderer
                    .cmd_draw(vk::CommandBuffer::null(), 0, &old, None)
            };
            let message = refused.expect_err("a target of the old size").to_string();
            assert!(message.contains("made for"), "{name}: {message}");

            host.renderer.resize(extent(first)).expect("resize back");
            host.resize_image(first);
            let back = host.render(&first_target, None);
            assert_images_close(&format!("{name}-back"), &back, &before, &SAME);
        }
        let mut host = Host::new(
            ctx,
            scene(CASES[0], false),
            first,
            TargetDesc::offscreen(FORMAT.vk(), 40, 32),
        );
        let message = host
            .renderer
            .resize(extent([0, 32]))
            .expect_err("empty")
            .to_string();
        assert!(message.contains("0x32"), "{message}");
    });
}

/// Drawn into a 4x multisampled image over the host's quads (drawn at 4x with a depth buffer
/// of 4 samples, resolved to sample 0 for the volume to read, as docs/EMBEDDING.md asks of a
/// host) and resolved, every method gives its single-sampled image except where an edge
/// crosses a pixel: a quad's, or a proxy polygon's, where coverage is partial and the resolve
/// averages what covers the pixel's samples.
#[test]
fn a_multisampled_target_resolves_to_the_single_sampled_image_inside_the_proxy() {
    with_context(|ctx| {
        let samples = vk::SampleCountFlags::TYPE_4;
        if !ctx
            .limits()
            .framebuffer_color_sample_counts
            .contains(samples)
        {
            println!("the device renders no 4x colour; nothing to check");
            return;
        }
        let size = [48, 36];
        let single = target(ctx, size);
        let multi = Image::new(
            ctx,
            ImageDesc::new_2d(FORMAT.vk(), size)
                .samples(samples)
                .usage(vk::ImageUsageFlags::COLOR_ATTACHMENT),
            "multisampled target",
        )
        .expect("image");
        let resolved = target(ctx, size);
        for case in CASES {
            let name = format!("targets-msaa-{}", name(case));
            let desc = TargetDesc {
                samples,
                ..TargetDesc::offscreen(FORMAT.vk(), size[0], size[1])
            };
            let mut host = Host::new(ctx, scene(case, true), size, desc);
            host.prepare();
            let view = TargetView {
                image: multi.raw(),
                view: multi.view(),
                ..single.view()
            };
            ctx.submit_and_wait(|cmd| {
                let device = ctx.device();
                // SAFETY: `cmd` records outside a scope; everything used outlives the wait.
                unsafe {
                    let barriers = [
                        image_barrier(multi.raw(), Access::Reused, Access::ColorAttachment),
                        image_barrier(
                            resolved.image().raw(),
                            Access::Reused,
                            Access::ColorAttachment,
                        ),
                    ];
                    dvr::vulkan::barrier::cmd_image_barriers(device, cmd, &barriers);
                    let with_depth = host.cmd_host_scene(cmd, &view);
                    host.renderer.cmd_draw(cmd, 0, &with_depth, None)?;
                    cmd_image_barrier(
                        device,
                        cmd,
                        multi.raw(),
                        (Access::ColorAttachment, Access::ColorAttachment),
                    );
                    cmd_resolve(device, cmd, &multi, &resolved, extent(size));
                }
                Ok(())
            })
            .expect("frame");
            let actual = resolved
                .read_back(ctx, Access::ColorAttachment)
                .expect("read");
            let mut alone = Host::new(
                ctx,
                scene(case, true),
                size,
                TargetDesc::offscreen(FORMAT.vk(), size[0], size[1]),
            );
            let expected = alone.render(&single, None);
            // Edges cross at most the pixels along the quads' and the box's outlines and, for
            // the slicers, the outlines of the faces the slices end on: a quarter of the image.
            let edges = Bounds {
                threshold: SAME.threshold,
                max_failing_pixels: (size[0] * size[1] / 4) as usize,
                rmse: 0.01,
                alpha: true,
            };
            assert_images_close(&name, &actual, &expected, &edges);
        }
    });
}

/// A scope with `multi` (in `COLOR_ATTACHMENT_OPTIMAL`) kept and resolved into `resolved`.
///
/// # Safety
/// `cmd` records outside a rendering scope; both images are colour attachments of `extent`.
unsafe fn cmd_resolve(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    multi: &Image,
    resolved: &RenderTarget,
    extent: vk::Extent2D,
) {
    let color = [vk::RenderingAttachmentInfo::default()
        .image_view(multi.view())
        .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::LOAD)
        .store_op(vk::AttachmentStoreOp::STORE)
        .resolve_mode(vk::ResolveModeFlags::AVERAGE)
        .resolve_image_view(resolved.image().view())
        .resolve_image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)];
    let info = vk::RenderingInfo::default()
        .render_area(vk::Rect2D {
            offset: vk::Offset2D::default(),
            extent,
        })
        .layer_count(1)
        .color_attachments(&color);
    // SAFETY: upheld by the caller.
    unsafe {
        device.cmd_begin_rendering(cmd, &info);
        device.cmd_end_rendering(cmd);
    }
}

/// Recorded in two parts, the work before the scope outside it and the last pass inside a
/// scope the host began over its region with its depth bound read-only, every method draws
/// what `cmd_draw` does; the parts out of order, or `cmd_draw` for a scope renderer, are
/// refused in one line.
#[test]
fn the_last_pass_recorded_in_the_hosts_scope_draws_what_cmd_draw_does() {
    with_context(|ctx| {
        let (image, size) = ([64, 50], [48, 36]);
        let region = vk::Rect2D {
            offset: vk::Offset2D { x: 7, y: 11 },
            extent: extent(size),
        };
        let big = target(ctx, image);
        for case in CASES {
            let name = format!("targets-scope-{}", name(case));
            let own = TargetDesc::offscreen(FORMAT.vk(), size[0], size[1]);
            let mut alone = Host::new(ctx, scene(case, true), image, own);
            let expected = alone.render(&big, Some(region));
            let scoped = TargetDesc {
                host_scope: Some(HostScope {
                    depth_attachment_format: DEPTH_FORMAT,
                    stencil_attachment_format: vk::Format::UNDEFINED,
                }),
                ..own
            };
            let mut host = Host::new(ctx, scene(case, true), image, scoped);

            host.prepare();
            let view = TargetView {
                region: Some(region),
                ..big.view()
            };
            // SAFETY: each is refused before anything is recorded.
            let (whole, early) = unsafe {
                (
                    host.renderer
                        .cmd_draw(vk::CommandBuffer::null(), 0, &view, None),
                    host.renderer
                        .cmd_draw_in_scope(vk::CommandBuffer::null(), 0, &view),
                )
            };
            let whole = whole.expect_err("cmd_draw in a scope renderer").to_string();
            assert!(whole.contains("cmd_draw_before_scope"), "{name}: {whole}");
            let early = early.expect_err("in scope before").to_string();
            assert!(early.contains("was not recorded"), "{name}: {early}");

            let actual = host.render_with(&big, Some(region), |host, cmd, target| {
                let device = host.ctx.device();
                // SAFETY: the host's depth is read-only from here to the scope's end.
                unsafe {
                    host.renderer.cmd_draw_before_scope(cmd, 0, target, None)?;
                    cmd_begin_host_scope(device, cmd, target);
                    host.renderer.cmd_draw_in_scope(cmd, 0, target)?;
                    device.cmd_end_rendering(cmd);
                }
                Ok(())
            });
            assert_images_close(&name, &actual, &expected, &SAME);

            // The last pass for another region than the work before the scope: refused.
            host.render_with(&big, Some(region), |host, cmd, target| {
                let moved = TargetView {
                    region: Some(vk::Rect2D {
                        offset: vk::Offset2D { x: 8, y: 11 },
                        ..region
                    }),
                    ..*target
                };
                // SAFETY: the work before the scope is recorded; the last pass is refused
                // before anything is recorded.
                let refused = unsafe {
                    host.renderer.cmd_draw_before_scope(cmd, 0, target, None)?;
                    host.renderer
                        .cmd_draw_in_scope(vk::CommandBuffer::null(), 0, &moved)
                };
                let message = refused.expect_err("another region").to_string();
                assert!(message.contains("is for the region"), "{name}: {message}");
                Ok(())
            });
        }
    });
}

/// The host's scope over `target`'s region: its colour kept, its depth bound read-only.
///
/// # Safety
/// `cmd` records outside a rendering scope; the depth is in `DEPTH_STENCIL_READ_ONLY_OPTIMAL`
/// with its writes visible to the fragment tests.
unsafe fn cmd_begin_host_scope(device: &ash::Device, cmd: vk::CommandBuffer, target: &TargetView) {
    let color = [vk::RenderingAttachmentInfo::default()
        .image_view(target.view)
        .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::LOAD)
        .store_op(vk::AttachmentStoreOp::STORE)];
    let depth = target.depth.expect("the host's depth");
    let depth = vk::RenderingAttachmentInfo::default()
        .image_view(depth.view)
        .image_layout(vk::ImageLayout::DEPTH_STENCIL_READ_ONLY_OPTIMAL)
        .load_op(vk::AttachmentLoadOp::LOAD)
        .store_op(vk::AttachmentStoreOp::NONE);
    let info = vk::RenderingInfo::default()
        .render_area(target.region())
        .layer_count(1)
        .color_attachments(&color)
        .depth_attachment(&depth);
    // SAFETY: upheld by the caller.
    unsafe { device.cmd_begin_rendering(cmd, &info) };
}

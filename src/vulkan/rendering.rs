//! Dynamic-rendering scopes: one helper to begin them, so every renderer states only what each
//! attachment starts as.

use ash::vk;

use super::pipeline::cmd_set_viewport;

/// What a colour attachment holds when a rendering scope begins.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Load {
    /// Cleared to this value.
    Clear([f32; 4]),
    /// What an earlier scope left there.
    Keep,
    /// Anything: every pixel will be written.
    DontCare,
}

/// Begins a rendering scope over `extent` (from the origin) with `colors` (in `COLOR_ATTACHMENT_OPTIMAL`) and
/// optionally a depth view (in `DEPTH_STENCIL_ATTACHMENT_OPTIMAL`, valid without
/// `separateDepthStencilLayouts`; `Some(clear)` clears it, `None`
/// keeps it), and sets the viewport and scissor to the whole extent.
///
/// # Safety
/// `cmd` must be recording on `device` outside a rendering scope, and the views must be in
/// the layouts named above.
pub unsafe fn cmd_begin_rendering(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    extent: vk::Extent2D,
    colors: &[(vk::ImageView, Load)],
    depth: Option<(vk::ImageView, Option<f32>)>,
) {
    // SAFETY: forwarded from the caller.
    unsafe { begin_rendering(device, cmd, whole(extent), colors, (depth, None)) };
}

/// [`cmd_begin_rendering`] over `area` of the attachments: a pass onto a region of a host's
/// image.
///
/// # Safety
/// As [`cmd_begin_rendering`]; `area` lies inside the attachments.
pub unsafe fn cmd_begin_rendering_in(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    area: vk::Rect2D,
    colors: &[(vk::ImageView, Load)],
    depth: Option<(vk::ImageView, Option<f32>)>,
) {
    // SAFETY: forwarded from the caller.
    unsafe { begin_rendering(device, cmd, area, colors, (depth, None)) };
}

/// [`cmd_begin_rendering_in`] with a multisampled depth view cleared to `clear`, resolved at
/// the scope's end (sample 0) into `resolved`, a one-sample depth view: both in
/// `DEPTH_STENCIL_ATTACHMENT_OPTIMAL`; the multisampled depth is not kept.
///
/// # Safety
/// As [`cmd_begin_rendering_in`].
pub unsafe fn cmd_begin_rendering_resolving_depth(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    area: vk::Rect2D,
    colors: &[(vk::ImageView, Load)],
    ((depth, clear), resolved): ((vk::ImageView, f32), vk::ImageView),
) {
    let attachments = color_attachments(colors);
    let layout = vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL;
    let depth_attachment = vk::RenderingAttachmentInfo::default()
        .image_view(depth)
        .image_layout(layout)
        .load_op(vk::AttachmentLoadOp::CLEAR)
        .store_op(vk::AttachmentStoreOp::DONT_CARE)
        .clear_value(vk::ClearValue {
            depth_stencil: vk::ClearDepthStencilValue {
                depth: clear,
                stencil: 0,
            },
        })
        .resolve_mode(vk::ResolveModeFlags::SAMPLE_ZERO)
        .resolve_image_view(resolved)
        .resolve_image_layout(layout);
    let info = vk::RenderingInfo::default()
        .render_area(area)
        .layer_count(1)
        .color_attachments(&attachments)
        .depth_attachment(&depth_attachment);
    // SAFETY: upheld by the caller.
    unsafe {
        device.cmd_begin_rendering(cmd, &info);
        cmd_set_viewport(device, cmd, area);
    }
}

/// The rectangle of `extent` from the origin.
fn whole(extent: vk::Extent2D) -> vk::Rect2D {
    vk::Rect2D {
        offset: vk::Offset2D::default(),
        extent,
    }
}

/// [`cmd_begin_rendering_in`] with a stencil view (in `DEPTH_STENCIL_ATTACHMENT_OPTIMAL`, of
/// the area's size) cleared to `clear`, whose contents are not kept after the scope.
///
/// # Safety
/// As [`cmd_begin_rendering_in`].
pub unsafe fn cmd_begin_rendering_with_stencil(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    area: vk::Rect2D,
    colors: &[(vk::ImageView, Load)],
    (stencil, clear): (vk::ImageView, u32),
) {
    // SAFETY: forwarded from the caller.
    unsafe { begin_rendering(device, cmd, area, colors, (None, Some((stencil, clear)))) };
}

/// The colour attachments of `colors`, in `COLOR_ATTACHMENT_OPTIMAL`, stored.
fn color_attachments(
    colors: &[(vk::ImageView, Load)],
) -> Vec<vk::RenderingAttachmentInfo<'static>> {
    colors
        .iter()
        .map(|&(view, load)| {
            let (op, clear) = match load {
                Load::Clear(value) => (vk::AttachmentLoadOp::CLEAR, value),
                Load::Keep => (vk::AttachmentLoadOp::LOAD, [0.0; 4]),
                Load::DontCare => (vk::AttachmentLoadOp::DONT_CARE, [0.0; 4]),
            };
            vk::RenderingAttachmentInfo::default()
                .image_view(view)
                .image_layout(vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL)
                .load_op(op)
                .store_op(vk::AttachmentStoreOp::STORE)
                .clear_value(vk::ClearValue {
                    color: vk::ClearColorValue { float32: clear },
                })
        })
        .collect()
}

/// A depth view and its clear value (`None`: kept).
type DepthAttachment = Option<(vk::ImageView, Option<f32>)>;
/// A stencil view and its clear value.
type StencilAttachment = Option<(vk::ImageView, u32)>;

/// # Safety
/// As [`cmd_begin_rendering`].
unsafe fn begin_rendering(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    area: vk::Rect2D,
    colors: &[(vk::ImageView, Load)],
    (depth, stencil): (DepthAttachment, StencilAttachment),
) {
    let attachments = color_attachments(colors);
    let depth_attachment = depth.map(|(view, clear)| {
        vk::RenderingAttachmentInfo::default()
            .image_view(view)
            .image_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
            .load_op(if clear.is_some() {
                vk::AttachmentLoadOp::CLEAR
            } else {
                vk::AttachmentLoadOp::LOAD
            })
            .store_op(vk::AttachmentStoreOp::STORE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: clear.unwrap_or(1.0),
                    stencil: 0,
                },
            })
    });
    let mut info = vk::RenderingInfo::default()
        .render_area(area)
        .layer_count(1)
        .color_attachments(&attachments);
    let stencil_attachment = stencil.map(|(view, clear)| {
        vk::RenderingAttachmentInfo::default()
            .image_view(view)
            .image_layout(vk::ImageLayout::DEPTH_STENCIL_ATTACHMENT_OPTIMAL)
            .load_op(vk::AttachmentLoadOp::CLEAR)
            .store_op(vk::AttachmentStoreOp::DONT_CARE)
            .clear_value(vk::ClearValue {
                depth_stencil: vk::ClearDepthStencilValue {
                    depth: 0.0,
                    stencil: clear,
                },
            })
    });
    if let Some(depth_attachment) = &depth_attachment {
        info = info.depth_attachment(depth_attachment);
    }
    if let Some(stencil_attachment) = &stencil_attachment {
        info = info.stencil_attachment(stencil_attachment);
    }
    // SAFETY: upheld by the caller.
    unsafe {
        device.cmd_begin_rendering(cmd, &info);
        cmd_set_viewport(device, cmd, area);
    }
}

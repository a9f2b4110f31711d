//! The fixed-function blend states compositing uses: the target is never read in a shader.

use ash::vk;

fn state(
    color: (vk::BlendFactor, vk::BlendFactor),
    alpha: (vk::BlendFactor, vk::BlendFactor),
    op: vk::BlendOp,
) -> vk::PipelineColorBlendAttachmentState {
    vk::PipelineColorBlendAttachmentState::default()
        .blend_enable(true)
        .src_color_blend_factor(color.0)
        .dst_color_blend_factor(color.1)
        .color_blend_op(op)
        .src_alpha_blend_factor(alpha.0)
        .dst_alpha_blend_factor(alpha.1)
        .alpha_blend_op(op)
        .color_write_mask(vk::ColorComponentFlags::RGBA)
}

use vk::BlendFactor as F;

/// Front to back ("under"): `dst += (1 - dst.a) * src`, premultiplied source.
pub fn under() -> vk::PipelineColorBlendAttachmentState {
    let factors = (F::ONE_MINUS_DST_ALPHA, F::ONE);
    state(factors, factors, vk::BlendOp::ADD)
}

/// Back to front ("over"): `dst = src + (1 - src.a) * dst`, premultiplied source.
pub fn over() -> vk::PipelineColorBlendAttachmentState {
    let factors = (F::ONE, F::ONE_MINUS_SRC_ALPHA);
    state(factors, factors, vk::BlendOp::ADD)
}

/// Attenuation only (x-ray): colour `dst *= 1 - src.a`; alpha accumulates as in `over`.
pub fn attenuate() -> vk::PipelineColorBlendAttachmentState {
    state(
        (F::ZERO, F::ONE_MINUS_SRC_ALPHA),
        (F::ONE, F::ONE_MINUS_SRC_ALPHA),
        vk::BlendOp::ADD,
    )
}

/// Per-channel maximum (MIP) or minimum (MinIP); factors are ignored by these ops.
pub fn extremum(op: vk::BlendOp) -> vk::PipelineColorBlendAttachmentState {
    state((F::ONE, F::ONE), (F::ONE, F::ONE), op)
}

/// No blending: the fragment replaces the target.
pub fn replace() -> vk::PipelineColorBlendAttachmentState {
    vk::PipelineColorBlendAttachmentState::default()
        .blend_enable(false)
        .color_write_mask(vk::ColorComponentFlags::RGBA)
}

//! The harness itself can fail: a deliberate misuse of Vulkan is counted as a validation error.

mod common;

use ash::vk;

#[test]
fn a_validation_error_is_counted() {
    let ctx = common::context();
    assert!(ctx.validation_enabled());
    let before = ctx.validation_errors();
    // A buffer with no usage flags violates VUID-VkBufferCreateInfo-usage-requiredbitmask.
    let info = vk::BufferCreateInfo::default().size(16);
    // SAFETY: a deliberately invalid but harmless create info; the buffer is destroyed at once.
    unsafe {
        if let Ok(buffer) = ctx.device().create_buffer(&info, None) {
            ctx.device().destroy_buffer(buffer, None);
        }
    }
    assert!(
        ctx.validation_errors() > before,
        "the messenger must count validation errors"
    );
}

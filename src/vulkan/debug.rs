//! The validation-layer messenger: prints what the layer says and counts its errors, so a test
//! harness can fail any test that produced one.

use std::ffi::{c_void, CStr};
use std::sync::atomic::{AtomicU64, Ordering};

use ash::vk;

/// Counts of what the validation layer reported through the messenger.
#[derive(Debug, Default)]
pub struct ValidationCounter {
    errors: AtomicU64,
    warnings: AtomicU64,
}

impl ValidationCounter {
    /// Validation errors reported so far.
    pub fn errors(&self) -> u64 {
        self.errors.load(Ordering::Relaxed)
    }

    /// Validation and performance warnings reported so far.
    pub fn warnings(&self) -> u64 {
        self.warnings.load(Ordering::Relaxed)
    }
}

/// The create-info of the messenger that feeds `counter`; `counter` must outlive the messenger.
pub fn messenger_info(
    counter: &ValidationCounter,
) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE
                | vk::DebugUtilsMessageTypeFlagsEXT::GENERAL,
        )
        .pfn_user_callback(Some(on_message))
        .user_data(std::ptr::from_ref(counter).cast_mut().cast())
}

/// The messenger's callback: counts the message and prints it to stderr.
///
/// # Safety
/// Called only by the loader, with `data` null or valid callback data, and `user_data` null or
/// the [`ValidationCounter`] registered by [`messenger_info`], still alive.
unsafe extern "system" fn on_message(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    kind: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user_data: *mut c_void,
) -> vk::Bool32 {
    // SAFETY: the loader passes valid callback data; user_data is the counter registered in
    // `messenger_info`, which the context keeps alive until the messenger is destroyed.
    let (message, counter) = unsafe {
        let message = if data.is_null() || (*data).p_message.is_null() {
            String::from("(no message)")
        } else {
            CStr::from_ptr((*data).p_message)
                .to_string_lossy()
                .into_owned()
        };
        (message, user_data.cast::<ValidationCounter>().as_ref())
    };
    let is_error = severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR);
    if let Some(counter) = counter {
        let slot = if is_error {
            &counter.errors
        } else {
            &counter.warnings
        };
        slot.fetch_add(1, Ordering::Relaxed);
    }
    let label = if is_error { "error" } else { "warning" };
    eprintln!("[vulkan {label} {kind:?}] {message}");
    vk::FALSE
}

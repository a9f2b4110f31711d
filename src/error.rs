//! One error type for the whole library. Vulkan failures carry the operation that failed, so a
//! message reads "vkCreateImage (volume 3D image): ERROR_OUT_OF_DEVICE_MEMORY".

use std::path::PathBuf;

use ash::vk;

/// Everything the library can fail with.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The Vulkan loader (libvulkan.so.1) could not be opened.
    #[error("cannot load the Vulkan loader: {0}")]
    Loader(String),
    /// The device was lost (`VK_ERROR_DEVICE_LOST`): every resource made on it must be
    /// dropped and the device recreated.
    #[error("{operation}: the Vulkan device was lost")]
    DeviceLost { operation: &'static str },
    /// A swapchain no longer matches its surface (`VK_ERROR_OUT_OF_DATE_KHR`): recreate it.
    #[error("{operation}: the surface changed; the swapchain must be recreated")]
    SurfaceOutOfDate { operation: &'static str },
    /// A Vulkan call returned an error code.
    #[error("{operation}: {result}")]
    Vulkan {
        operation: &'static str,
        result: vk::Result,
    },
    /// No physical device satisfies the requirements (Vulkan 1.3 and the features the renderer uses).
    #[error("no suitable Vulkan device: {0}")]
    NoSuitableDevice(String),
    /// A required instance layer or extension is missing.
    #[error("missing Vulkan {kind} {name}")]
    Missing { kind: &'static str, name: String },
    /// gpu-allocator failed to allocate or free memory.
    #[error("memory allocation ({what}): {source}")]
    Allocation {
        what: &'static str,
        #[source]
        source: gpu_allocator::AllocationError,
    },
    /// The device cannot hold a resource (dimension limits, format support or memory budget).
    #[error("the device cannot hold {what}: {reason}")]
    DeviceLimit { what: String, reason: String },
    /// Memory the device (or the context's budget cap) cannot give: what for, how much is
    /// needed, how much is available.
    #[error("{what} needs {}, {} available{}", mib(*needed), mib(*available), cap.map_or_else(String::new, |c| format!(" (the context's memory budget is {})", mib(c))))]
    OutOfMemoryBudget {
        what: String,
        needed: u64,
        available: u64,
        /// The context's cap, when one is set.
        cap: Option<u64>,
    },
    /// A format lacks a capability the renderer needs.
    #[error("format {format:?} does not support {feature}")]
    FormatUnsupported {
        format: vk::Format,
        feature: &'static str,
    },
    /// An embedded SPIR-V module is missing or malformed (a build problem).
    #[error("shader {0}: not embedded or malformed")]
    Shader(String),
    /// Input data (volume, transfer function, scene, camera) is invalid.
    #[error("{0}")]
    Invalid(String),
    /// A file could not be read or parsed; the message names the file.
    #[error("{}: {message}", one_line(path))]
    File { path: PathBuf, message: String },
    /// Two images differ by more than a comparison's bounds (`testing::check_images`); the
    /// actual, expected and difference images were written to `files`.
    #[error("{name}: {summary} exceeds {bounds}; wrote {}", files.iter().map(|f| one_line(f)).collect::<Vec<_>>().join(", "))]
    ImagesDiffer {
        name: String,
        summary: String,
        bounds: String,
        files: Vec<PathBuf>,
    },
    /// An image could not be encoded or written.
    #[error("{}: {message}", one_line(path))]
    Output { path: PathBuf, message: String },
}

/// Bytes in MiB, with a decimal.
/// A size for messages: MiB from one MiB on, KiB or bytes below (a 1K budget is not "0.0 MiB").
pub fn mib(bytes: u64) -> String {
    match bytes {
        0..1024 => format!("{bytes} bytes"),
        1024..1_048_576 => format!("{:.1} KiB", bytes as f64 / 1024.0),
        _ => format!("{:.1} MiB", bytes as f64 / (1u64 << 20) as f64),
    }
}

/// A path as one line: control characters (a newline in a file name) are escaped, so every
/// error stays the one line `dvr` promises.
fn one_line(path: &std::path::Path) -> String {
    path.display()
        .to_string()
        .chars()
        .flat_map(|c| {
            if c.is_control() {
                c.escape_default().collect::<Vec<_>>()
            } else {
                vec![c]
            }
        })
        .collect()
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An [`Error::Invalid`] from anything printable.
    pub fn invalid(message: impl Into<String>) -> Self {
        Self::Invalid(message.into())
    }

    /// The error of Vulkan call `operation` returning `result`: device loss and out-of-date
    /// surfaces get variants of their own, as a host handles them apart.
    pub fn from_vk(operation: &'static str, result: vk::Result) -> Self {
        match result {
            vk::Result::ERROR_DEVICE_LOST => Self::DeviceLost { operation },
            vk::Result::ERROR_OUT_OF_DATE_KHR => Self::SurfaceOutOfDate { operation },
            result => Self::Vulkan { operation, result },
        }
    }

    /// An [`Error::File`] naming `path`.
    pub fn file(path: impl Into<PathBuf>, message: impl std::fmt::Display) -> Self {
        Self::File {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

/// Attaches the name of the Vulkan operation to a `VkResult` (for hosts too: `dvr view` uses it).
pub trait VkContext<T> {
    fn vk(self, operation: &'static str) -> Result<T>;
}

impl<T> VkContext<T> for std::result::Result<T, vk::Result> {
    fn vk(self, operation: &'static str) -> Result<T> {
        self.map_err(|result| Error::from_vk(operation, result))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn device_loss_and_stale_surfaces_are_typed() {
        let lost: Result<()> = Err(vk::Result::ERROR_DEVICE_LOST).vk("vkQueueSubmit");
        assert!(matches!(
            lost,
            Err(Error::DeviceLost {
                operation: "vkQueueSubmit"
            })
        ));
        let stale: Result<()> = Err(vk::Result::ERROR_OUT_OF_DATE_KHR).vk("vkQueuePresentKHR");
        assert!(matches!(stale, Err(Error::SurfaceOutOfDate { .. })));
        let other: Result<()> = Err(vk::Result::ERROR_OUT_OF_DEVICE_MEMORY).vk("vkAllocateMemory");
        assert!(matches!(other, Err(Error::Vulkan { .. })));
    }
}

/// A number for messages: as Rust writes it where that is short, else in scientific form
/// (`1e-300`, not 302 characters; `1.2345678901234567e38`, not 39 digits).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Short(pub f64);

impl std::fmt::Display for Short {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let plain = self.0.to_string();
        if plain.len() <= 16 {
            f.write_str(&plain)
        } else {
            write!(f, "{:e}", self.0)
        }
    }
}

#[cfg(test)]
mod short_tests {
    use super::{mib, Short};

    #[test]
    fn sizes_below_a_mebibyte_are_not_zero() {
        assert_eq!(mib(1024), "1.0 KiB");
        assert_eq!(mib(100), "100 bytes");
        assert_eq!(mib(3 << 20), "3.0 MiB");
    }

    #[test]
    fn numbers_in_messages_stay_short_and_exact() {
        assert_eq!(Short(0.002).to_string(), "0.002");
        assert_eq!(Short(1e-300).to_string(), "1e-300");
        assert_eq!(
            Short(1.2345678901234567e38).to_string(),
            "1.2345678901234567e38"
        );
        assert_eq!(
            Short(f64::from(1e30f32)).to_string(),
            "1.0000000150474662e30"
        );
        assert_eq!(Short(65504.0).to_string(), "65504");
        assert_eq!(Short(f64::NAN).to_string(), "NaN");
        assert_eq!(Short(-1.4e-45).to_string(), "-1.4e-45");
    }
}

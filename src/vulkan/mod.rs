//! Vulkan plumbing, one concept per file.
//!
//! The context, by concept: [`context`] (the [`Context`] type, its shared state and
//! accessors), [`instance`] (instance, layers, validation policy), [`debug`] (the validation
//! messenger and its counts), [`physical_device`] (choice, `DVR_DEVICE`, properties, limits and
//! feature queries), [`device`] (the logical device, its queue and required features), [`host`]
//! (borrowed handles and who destroys what). Resources: [`buffer`], [`image`], [`sampler`],
//! [`staging`] (uploads and readbacks), [`commands`] (one-shot submissions), [`barrier`],
//! [`descriptor`], [`pipeline`], [`rendering`] (dynamic rendering), [`query`] (timestamps and
//! pipeline statistics), [`shaders`], [`interface`] (the uniform and push-constant blocks as
//! structs, and what each pipeline declares, for the reflection test).
//!
//! Design notes:
//! - [`Context`] is a cheap clone of an `Arc`: every resource keeps one, so the device outlives
//!   what was made on it, and RAII destroys resources in any order. A context is created by the
//!   library ([`Context::new`]) or wraps a host's handles ([`Context::from_host`]); borrowed
//!   handles are never destroyed.
//! - Memory comes from gpu-allocator behind `Arc<Mutex<_>>`, the host's one when it lends it.
//! - Barriers are synchronization2 and expressed as typed [`Access`] states mapped to
//!   (stage, access, layout) in one table ([`barrier`]).
//! - Shaders are SPIR-V embedded at build time ([`shaders`]).

pub mod barrier;
pub mod buffer;
pub mod commands;
pub mod context;
pub mod debug;
pub mod descriptor;
pub mod device;
pub mod host;
pub mod image;
pub mod instance;
pub mod interface;
pub mod ledger;
pub mod physical_device;
pub mod pipeline;
pub mod query;
pub mod rendering;
pub(crate) mod retire;
pub mod sampler;
pub mod shaders;
pub mod staging;
pub mod voxel_pass;

pub use barrier::Access;
pub use buffer::{Buffer, BufferDesc};
pub use context::{Context, ContextDesc};
pub use device::{required_device_features, DeviceFeatures};
pub use host::{HostHandles, RawHostHandles};
pub use image::{Image, ImageDesc, SharedTexture};
pub use instance::Validation;
pub use ledger::{ResourceEntry, ResourceKind, ResourceReport, Role};
pub use physical_device::OptionalFeatures;
pub use sampler::Sampler;
